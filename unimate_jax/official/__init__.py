"""Released UniMate checkpoints on our TADiT: families, parameter conversion, the official call.

- `family.model_config(official_json)` -> our config (`model` section + `family`);
- `params.state_dict_shapes(model_cfg)` / `params.from_state_dict(tensors, model_cfg)`;
- `forward(model, x, timesteps, cond, force_mask=False)` -> numpy (B, J, 12, T);
- `apply(params, model_cfg, x, t, cond, force_mask)`: the jittable core.
"""
from unimate_jax.official.family import FamilyError, OfficialModel, family_name, model_config
from unimate_jax.official.forward import apply, forward
from unimate_jax.official.params import ParamsError, from_state_dict, state_dict_shapes

__all__ = ["FamilyError", "OfficialModel", "ParamsError", "apply", "family_name", "forward",
           "from_state_dict", "model_config", "state_dict_shapes"]
