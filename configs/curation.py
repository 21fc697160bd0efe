"""Curation thresholds (paper Alg. 1): `unimate preprocess SRC --out DIR --config configs/curation.py[:variant]`.

Variants (comma-separated):
  (none)     the documented defaults of `unimate_jax.data.curation.default_config()`
  strict     tighter plausibility limits and a higher static threshold
  lenient    looser limits (keeps more of a noisy corpus)
  no_filter  static and implausibility filters off (the paper's curation ablation)
"""
from unimate_jax.data.curation import default_config


def get_config(arg: str = ""):
    config = default_config()
    for variant in filter(None, (arg or "").split(",")):
        if variant == "strict":
            config.static_threshold = 0.02
            config.max_root_speed = 10.0
            config.max_angular_speed = 30.0
        elif variant == "lenient":
            config.static_threshold = 0.005
            config.max_root_speed = 40.0
            config.max_angular_speed = 90.0
        elif variant == "no_filter":
            config.static_threshold = 0.0
            config.max_root_speed = float("inf")
            config.max_angular_speed = float("inf")
        else:
            raise ValueError(f"unknown curation variant {variant!r} (expected strict, lenient, no_filter)")
    return config
