"""Curation thresholds (paper Alg. 1): `unimate preprocess SRC --out DIR --config configs/curation.py[:variant]`.

Variants (comma-separated):
  (none)     the documented defaults of `unimate_jax.data.curation.default_config()`
  strict     tighter plausibility limits and a higher static threshold
  lenient    looser limits (keeps more of a noisy corpus)
  no_filter  static and implausibility filters off (the paper's curation ablation)
"""
from unimate_jax.config_loading import apply_variants
from unimate_jax.data.curation import default_config


def _limits(static_threshold: float, max_root_speed: float, max_angular_speed: float):
    def handler(config, value):
        config.static_threshold = static_threshold
        config.max_root_speed = max_root_speed
        config.max_angular_speed = max_angular_speed
    return handler


VARIANTS = {
    "strict": _limits(0.02, 10.0, 30.0),
    "lenient": _limits(0.005, 40.0, 90.0),
    "no_filter": _limits(0.0, float("inf"), float("inf")),
}


def get_config(arg: str = ""):
    return apply_variants(default_config(), arg, VARIANTS, what="curation")
