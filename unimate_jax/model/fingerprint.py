"""The model fingerprint: hashes of the parameter tree and of the model config that shapes it.

Training workdirs (`train.checkpoint`) and model files (`inference.model_file`) store one, so that a run
never resumes another model's checkpoints and a model file is refused when its parameters do not
match its config. numpy/JAX only (no Orbax), so loading a model file stays light.
"""
from __future__ import annotations

import json

import jax

from unimate_jax.fileio import json_hash
from unimate_jax.model.options import OPTIONS, shape_items

# Model-config keys that change how the model computes, not which parameters it has or what
# they mean, so a workdir resumes across them: compute dtype, attention kernel, the padding
# buckets of the joint axis and the clip length (positions enter through RoPE, no table).
# Every other key (widths, depths, switches, rope_base, ...) is part of the model identity.
COMPUTE_ONLY_KEYS = frozenset({"attention_impl", "dtype", "joint_buckets", "num_frames"})


def _json_model(model_config) -> dict:
    """The model section as plain JSON values (tuples -> lists), as fingerprint.json stores it."""
    model = model_config.to_dict() if hasattr(model_config, "to_dict") else dict(model_config)
    return json.loads(json.dumps(model, default=str))


def shape_config(model_config) -> dict:
    """The model-config entries that shape the parameters: all but COMPUTE_ONLY_KEYS."""
    # Options at their default are left out, so configs from before they existed hash the same.
    return {k: v for k, v in shape_items(_json_model(model_config)).items()
            if k not in COMPUTE_ONLY_KEYS}


def fingerprint(model_config, abstract_params) -> dict:
    """Hashes of the parameter-shaping model config and of the param tree (paths, shapes, dtypes).

    `abstract_params` may be ShapeDtypeStructs or arrays (only shapes and dtypes are read).
    """
    leaves = jax.tree_util.tree_flatten_with_path(abstract_params)[0]
    tree = [[jax.tree_util.keystr(p), list(x.shape), str(x.dtype)] for p, x in leaves]
    model = _json_model(model_config)
    return {
        "shape_config_hash": json_hash(shape_config(model)),
        "param_tree_hash": json_hash(tree),
        "param_count": int(sum(int(x.size) for _, x in leaves)),
        "model_config": model,
    }


def differing_keys(found: dict, expected: dict) -> str:
    old, new = found.get("model_config"), expected.get("model_config")
    if not isinstance(old, dict) or not isinstance(new, dict):
        return ""
    get = lambda d, k: d.get(k, OPTIONS[k][0] if k in OPTIONS else None)
    keys = sorted(k for k in set(old) | set(new)
                  if k not in COMPUTE_ONLY_KEYS and get(old, k) != get(new, k))
    return f": {', '.join(f'{k} {get(old, k)!r} -> {get(new, k)!r}' for k in keys)}" if keys else ""
