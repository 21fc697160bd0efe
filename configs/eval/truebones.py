"""The paper's held-out Truebones split as a config file
(`--config configs/eval/truebones.py:data_dir=DIR`); the split itself ships in the package:
`unimate_jax.eval.configs.truebones` (`--config truebones`)."""
from unimate_jax.eval.configs.truebones import get_config  # noqa: F401
