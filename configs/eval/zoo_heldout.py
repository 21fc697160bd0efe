"""The zoo held-out split as a config file (`--config configs/eval/zoo_heldout.py[:variant]`);
the split itself ships in the package: `unimate_jax.eval.configs.zoo_heldout` (`--config zoo_heldout`)."""
from unimate_jax.eval.configs.zoo_heldout import get_config  # noqa: F401
