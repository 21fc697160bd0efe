"""Config schema of TADiT, the flow objective and the sampler, plus variant-string parsing.

`configs/*.py` stay thin: they call `base_config(**model_overrides)` and `apply_variants(config,
arg)`. Other sections (train, data, mesh) register their own variant tokens by passing extra
handlers to `apply_variants`, so one comma-separated string selects everything, e.g.
`configs/paper.py:no_spec_rope,bf16,frames=180`.
"""
from __future__ import annotations

from typing import Callable, Mapping

import ml_collections

from unimate_jax import config_loading
from unimate_jax.config_loading import int_arg, set_float, set_int, set_value  # noqa: F401 (handlers)
from unimate_jax.data.buckets import DEFAULT_JOINT_BUCKETS
from unimate_jax.model.options import add_defaults, validate_options
from unimate_jax.errors import ConfigError  # re-exported: `model.config.ConfigError` is the same class



def model_config(**overrides) -> ml_collections.ConfigDict:
    """The `model` section (paper defaults: appendix "Architecture")."""
    m = ml_collections.ConfigDict()
    m.num_blocks = 8
    m.d_model = 512
    m.num_heads = 8
    m.ffn_dim = 2048            # SwiGLU hidden = 4d
    m.d_e = 128                 # graph-bias table width
    m.m = 8                     # spectral coordinates (Laplacian eigenvectors)
    m.signnet_hidden = 32       # width of MLP_sym per eigenvector
    m.n_q = 4                   # pooling queries of the topological conditioner
    m.text_dim = 768            # FLAN-T5-Base; 384 for all-MiniLM-L6-v2
    m.name_dim = 768            # joint-name text embedding width (same encoder)
    m.feature_dim = 12
    m.max_hops = 32             # hop distances are clipped here; max_hops + 1 = padded pairs
    m.max_depth = 32
    m.joint_buckets = DEFAULT_JOINT_BUCKETS   # padded joint counts: one compile each
    m.num_frames = 60           # default clip length (benchmarks, sampling, info)
    m.rope_base = 10000.0
    m.use_graph_bias = True
    m.use_spec_rope = True
    m.spec_rope_backend = "signnet"         # "signnet" | "linear"
    m.use_topo_conditioner = True
    m.use_name_embedding = True
    m.text_conditioning = "pooled_adaln"    # "pooled_adaln" | "cross_attention"
    m.attention_impl = "xla"                # "xla" | "fused"
    m.dtype = "float32"                     # compute dtype; params are always float32
    add_defaults(m)                         # release-architecture options (model/options.py)
    for k, v in overrides.items():
        if k not in m:
            raise ConfigError(f"unknown model config key {k!r}")
        m[k] = v
    return m


def flow_config() -> ml_collections.ConfigDict:
    """The `flow` section (appendix "Training Objective" / "Training")."""
    f = ml_collections.ConfigDict()
    f.lambda_geo = 0.5
    f.lambda_smooth = 0.1
    f.p_uncond = 0.1
    f.loss_average = "sample"   # per-sample means (paper); "token": over the batch's valid entries
    f.geodesic_eps = 1e-6
    return f


def sampling_config() -> ml_collections.ConfigDict:
    """The `sampling` section (appendix "Inference")."""
    s = ml_collections.ConfigDict()
    s.num_steps = 50
    s.cfg_scale = 3.0
    return s


def base_config(**model_overrides) -> ml_collections.ConfigDict:
    config = ml_collections.ConfigDict()
    config.model = model_config(**model_overrides)
    config.flow = flow_config()
    config.sampling = sampling_config()
    return config


def _minilm(config, arg):
    """minilm: text and joint-name widths of the packaged all-MiniLM-L6-v2 (384)."""
    config.model.text_dim = config.model.name_dim = 384


def _frames(config, arg):
    """frames=N: the model's clip length, and the training window with it (when there is one)."""
    set_int("model.num_frames", "frames")(config, arg)
    if "data" in config:
        config.data.num_frames = config.model.num_frames
        config.data.zoo_frames = max(int(config.data.zoo_frames), config.model.num_frames)


# token -> handler(config, value_after_equals_or_None). Plain tokens ignore the value.
MODEL_VARIANTS: dict[str, Callable] = {
    "no_graph_bias": set_value("model.use_graph_bias", False),
    "no_spec_rope": set_value("model.use_spec_rope", False),
    "linear_rope": set_value("model.spec_rope_backend", "linear"),
    "no_topo": set_value("model.use_topo_conditioner", False),
    "no_names": set_value("model.use_name_embedding", False),
    "cross_attention": set_value("model.text_conditioning", "cross_attention"),
    "fused": set_value("model.attention_impl", "fused"),
    "bf16": set_value("model.dtype", "bfloat16"),
    "minilm": _minilm,
    "frames": _frames,
    "blocks": set_int("model.num_blocks", "blocks"),
    "steps": set_int("sampling.num_steps", "steps"),
    "cfg": set_float("sampling.cfg_scale", "cfg"),
}


def apply_variants(config: ml_collections.ConfigDict, arg: str,
                   handlers: Mapping[str, Callable] | None = None) -> ml_collections.ConfigDict:
    """Applies a comma-separated variant string ("no_topo,bf16,frames=180") in order.

    Args:
      config: the config to edit in place (also returned).
      arg: the variant string; "" leaves the config unchanged.
      handlers: extra tokens (e.g. train/data/mesh presets) merged over MODEL_VARIANTS.
    Raises:
      ConfigError naming the unknown token and listing the valid ones.
    """
    table = dict(MODEL_VARIANTS)
    table.update(handlers or {})
    config_loading.apply_variants(config, arg, table)
    validate_model_config(config.model)
    return config


def validate_model_config(m: ml_collections.ConfigDict) -> None:
    """Raises ConfigError on values the model cannot run with."""
    choices = {"spec_rope_backend": ("signnet", "linear"),
               "text_conditioning": ("pooled_adaln", "cross_attention"),
               "attention_impl": ("xla", "fused"),
               "dtype": ("float32", "bfloat16")}
    for key, valid in choices.items():
        if m[key] not in valid:
            raise ConfigError(f"model.{key} is {m[key]!r}; expected one of {', '.join(valid)}")
    if m.d_model % m.num_heads:
        raise ConfigError(f"model.d_model={m.d_model} is not divisible by num_heads={m.num_heads}")
    if (m.d_model // m.num_heads) % 2:
        raise ConfigError(f"per-head dim {m.d_model // m.num_heads} must be even for RoPE")
    if m.num_frames < 1 or m.num_blocks < 1:
        raise ConfigError("model.num_frames and model.num_blocks must be >= 1")
    validate_options(m)
