"""Architecture options of TADiT beyond the paper's: the choices the released checkpoints made.

One implementation runs both the paper's TADiT (every default below) and the released UniMate
families (`configs/released/`, `unimate_jax.official.family`). Model files written before these
options existed lack the keys, so the model reads them through `option`, which falls back to the
default; `shape_items` leaves default-valued options out of the fingerprint, so those files and
training workdirs keep their hashes.
"""
from __future__ import annotations

from unimate_jax.errors import ConfigError

# name -> (default, allowed values or a type). Defaults are the paper's TADiT.
OPTIONS: dict[str, tuple] = {
    # "factored": joint then temporal attention per block; "full": one attention over the
    # flattened (T+1) x J tokens, head channels split between Spec-RoPE and temporal RoPE.
    "attention_layout": ("factored", ("factored", "full")),
    # RoPE channel pairing: (2n, 2n+1) ("interleaved") or (n, n + Dh/2) ("half").
    "rope_pairing": ("interleaved", ("interleaved", "half")),
    "swiglu_bias": (False, bool),            # biases on the three SwiGLU projections
    "norm_weights": (False, bool),           # learned RMSNorm scales in every AdaLN sublayer
    "adaln_act": ("none", ("none", "silu")),  # activation applied to c before each W_c
    "signnet_activation": ("silu", ("silu", "gelu")),  # of MLP_sym and MLP_ang (gelu: exact erf)
    "signnet_rho_hidden": (0, int),          # hidden width of MLP_ang; 0 -> 2 * signnet_hidden
    # "paper": tables of max_hops + 2 hop buckets and every relation type, unbiased projections;
    # "scaled": max_hops + 1 hop buckets, `num_relations` types, biased projections times a learned
    # scalar per table.
    "graph_bias_style": ("paper", ("paper", "scaled")),
    "num_relations": (0, int),               # relation-table rows; 0 -> skeleton.NUM_RELATIONS
    "time_freq_dim": (0, int),               # width of the sinusoidal PE of tau; 0 -> d_model
    "time_scale": (1000.0, float),           # tau is multiplied by this before the PE
    # CFG null text: "learned" (a d-wide learned embedding), "zero" (the raw text vector zeroed
    # before the projection), "learned_raw" (a learned raw text vector, then the projection).
    "text_null": ("learned", ("learned", "zero", "learned_raw")),
    "text_adaln": (True, bool),              # c includes c_text (off: text only by cross-attention)
    "text_attn_gated": (True, bool),         # the text cross-attention sublayer is AdaLN-Zero gated
    # "paper": single-head pooling of n_q queries; "pma": a 4-head pooling block with RMSNorms,
    # residual, SwiGLU and an output projection (Set Transformer's PMA).
    "topo_style": ("paper", ("paper", "pma")),
    "root_embedders": (False, bool),         # root rows use their own rest and motion MLPs
    "rest_dim": (3, int),                    # width of the per-joint rest input P(j)
    "embed_skeleton_row": (False, bool),     # depth/name embeddings also on the skeleton slot
    # "paper": per-decoder AdaLN, root attention with QK-norm over num_heads; "shared": one shared
    # modulation before a 4-head root cross-attention (normed queries/keys, raw values).
    "head_style": ("paper", ("paper", "shared")),
    "zero_padded_outputs": (True, bool),     # velocity set to 0 on padded joints and frames
}


def option(model_config, name: str):
    """model_config[name], or the option's default where the config predates it."""
    default = OPTIONS[name][0]
    return model_config.get(name, default) if hasattr(model_config, "get") else default


def add_defaults(m) -> None:
    """Adds every option at its default to the model section `m` (in place)."""
    for name, (default, _) in OPTIONS.items():
        m[name] = default


def shape_items(model: dict) -> dict:
    """`model` without options at their default (fingerprints stay those of older files)."""
    return {k: v for k, v in model.items() if not (k in OPTIONS and v == OPTIONS[k][0])}


def validate_options(m) -> None:
    """Raises ConfigError on an option value the model cannot run with."""
    for name, (_, allowed) in OPTIONS.items():
        value = option(m, name)
        if isinstance(allowed, tuple):
            if value not in allowed:
                raise ConfigError(f"model.{name} is {value!r}; expected one of {', '.join(allowed)}")
        elif allowed is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"model.{name} must be true or false, got {value!r}")
        elif not isinstance(value, (int, float)) or isinstance(value, bool) or value < 0:
            raise ConfigError(f"model.{name} must be a non-negative number, got {value!r}")
    if option(m, "attention_layout") == "full" and (m.d_model // m.num_heads) % 4:
        raise ConfigError("model.attention_layout=full needs a per-head dim divisible by 4")
