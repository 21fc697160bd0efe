"""BERT encoder in Flax Linen (MiniLM, the offline default text encoder).

Post-LN transformer: word + absolute position + token-type embeddings, LayerNorm, then per layer
`LN(x + Attn(x))`, `LN(h + W2 act(W1 h))`. Loads Hugging Face `BertModel` safetensors
(`embeddings.word_embeddings.weight`, `encoder.layer.N.attention.self.query.weight`, ...,
optionally under a `bert.` prefix); Linear weights are stored (out, in) and transposed here.
The pooler is not ported: sentence embeddings are masked means of the last hidden states.
"""
from __future__ import annotations

import dataclasses
import os
from typing import Any, Mapping

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from unimate_jax.text.checkpoint import Checkpoint, flatten_tree, unflatten_tree
from unimate_jax.text.errors import TextEncoderError

_HIGHEST = jax.lax.Precision.HIGHEST


def activation(name: str):
    """The Hugging Face activation `name` (hidden_act / dense_act_fn) as a JAX function."""
    table = {
        "gelu": lambda x: jax.nn.gelu(x, approximate=False),
        "gelu_new": lambda x: jax.nn.gelu(x, approximate=True),
        "gelu_pytorch_tanh": lambda x: jax.nn.gelu(x, approximate=True),
        "gelu_fast": lambda x: jax.nn.gelu(x, approximate=True),
        "relu": jax.nn.relu,
        "silu": jax.nn.silu,
        "swish": jax.nn.silu,
    }
    if name not in table:
        raise TextEncoderError(f"unsupported activation {name!r} (expected one of {sorted(table)})")
    return table[name]


@dataclasses.dataclass(frozen=True)
class BertConfig:
    vocab_size: int
    hidden_size: int
    num_hidden_layers: int
    num_attention_heads: int
    intermediate_size: int
    max_position_embeddings: int = 512
    type_vocab_size: int = 2
    hidden_act: str = "gelu"
    layer_norm_eps: float = 1e-12
    pad_token_id: int = 0

    @classmethod
    def from_hf(cls, config: Mapping[str, Any]) -> "BertConfig":
        """From a Hugging Face `config.json` dict (model_type "bert")."""
        if config.get("position_embedding_type", "absolute") != "absolute":
            raise TextEncoderError(
                f"BERT position_embedding_type {config['position_embedding_type']!r} is not "
                "supported (expected 'absolute')")
        try:
            kwargs = {f.name: config[f.name] for f in dataclasses.fields(cls) if f.name in config}
            cfg = cls(**kwargs)
        except TypeError as e:
            raise TextEncoderError(f"BERT config.json is missing a field ({e})") from None
        if cfg.hidden_size % cfg.num_attention_heads:
            raise TextEncoderError(
                f"BERT hidden_size {cfg.hidden_size} is not a multiple of "
                f"num_attention_heads {cfg.num_attention_heads}")
        activation(cfg.hidden_act)
        return cfg


def _dense(features: int, name: str) -> nn.Dense:
    return nn.Dense(features, precision=_HIGHEST, name=name)


def _layer_norm(eps: float, name: str) -> nn.LayerNorm:
    # Two-pass variance, like torch, so float32 parity holds to 1e-5.
    return nn.LayerNorm(epsilon=eps, use_fast_variance=False, name=name)


def masked_softmax_attention(q, k, v, mask, scale: float, bias=None):
    """Multi-head attention over keys where `mask` is True.

    q, k, v: (N, L, H, Dh); mask: (N, L) bool (keys); bias: broadcastable to (N, H, L, L).
    Returns (N, L, H, Dh).
    """
    logits = jnp.einsum("nqhd,nkhd->nhqk", q, k, precision=_HIGHEST) * scale
    if bias is not None:
        logits = logits + bias
    logits = jnp.where(mask[:, None, None, :], logits, jnp.finfo(logits.dtype).min)
    weights = jax.nn.softmax(logits.astype(jnp.float32), axis=-1).astype(v.dtype)
    return jnp.einsum("nhqk,nkhd->nqhd", weights, v, precision=_HIGHEST)


class BertLayer(nn.Module):
    config: BertConfig

    @nn.compact
    def __call__(self, x, mask):
        c = self.config
        n, l, _ = x.shape
        heads, dh = c.num_attention_heads, c.hidden_size // c.num_attention_heads
        split = lambda t: t.reshape(n, l, heads, dh)
        q = split(_dense(c.hidden_size, "query")(x))
        k = split(_dense(c.hidden_size, "key")(x))
        v = split(_dense(c.hidden_size, "value")(x))
        ctx = masked_softmax_attention(q, k, v, mask, 1.0 / np.sqrt(dh)).reshape(n, l, -1)
        x = _layer_norm(c.layer_norm_eps, "attention_norm")(x + _dense(c.hidden_size, "attention_out")(ctx))
        h = activation(c.hidden_act)(_dense(c.intermediate_size, "intermediate")(x))
        return _layer_norm(c.layer_norm_eps, "output_norm")(x + _dense(c.hidden_size, "output")(h))


class BertEncoder(nn.Module):
    """input_ids (N, L) int, mask (N, L) bool -> last hidden states (N, L, hidden_size)."""

    config: BertConfig

    @nn.compact
    def __call__(self, input_ids, mask, token_type_ids=None):
        c = self.config
        length = input_ids.shape[1]
        if length > c.max_position_embeddings:
            raise TextEncoderError(
                f"BERT input length {length} exceeds max_position_embeddings "
                f"{c.max_position_embeddings}")
        if token_type_ids is None:
            token_type_ids = jnp.zeros_like(input_ids)
        x = nn.Embed(c.vocab_size, c.hidden_size, name="word_embeddings")(input_ids)
        x = x + nn.Embed(c.max_position_embeddings, c.hidden_size, name="position_embeddings")(
            jnp.arange(length)[None, :])
        x = x + nn.Embed(c.type_vocab_size, c.hidden_size, name="token_type_embeddings")(token_type_ids)
        x = _layer_norm(c.layer_norm_eps, "embeddings_norm")(x)
        mask = mask.astype(bool)
        for i in range(c.num_hidden_layers):
            x = BertLayer(c, name=f"layer_{i}")(x, mask)
        return x


def param_shapes(module: nn.Module) -> dict:
    """The module's parameter tree as ShapeDtypeStructs (no FLOPs, no memory)."""
    ids = jax.ShapeDtypeStruct((1, 1), jnp.int32)
    mask = jax.ShapeDtypeStruct((1, 1), jnp.bool_)
    return jax.eval_shape(module.init, jax.random.key(0), ids, mask)["params"]


def _hf_name(prefix: str, path: tuple[str, ...]) -> tuple[str, ...]:
    """Hugging Face tensor names (aliases) of the Flax parameter at `path`."""
    *mods, leaf = path
    if mods[0].startswith("layer_"):
        i = mods[0].split("_")[1]
        sub = {
            "query": "attention.self.query", "key": "attention.self.key",
            "value": "attention.self.value", "attention_out": "attention.output.dense",
            "attention_norm": "attention.output.LayerNorm", "intermediate": "intermediate.dense",
            "output": "output.dense", "output_norm": "output.LayerNorm",
        }[mods[1]]
        base = f"{prefix}encoder.layer.{i}.{sub}"
    elif mods[0] == "embeddings_norm":
        base = f"{prefix}embeddings.LayerNorm"
    else:
        base = f"{prefix}embeddings.{mods[0]}"
    if leaf in ("kernel", "embedding"):
        return (f"{base}.weight",)
    if leaf == "scale":  # old TF-converted checkpoints name LayerNorm params gamma/beta
        return (f"{base}.weight", f"{base}.gamma")
    return (f"{base}.bias", f"{base}.beta")


def load_params(checkpoint_dir: str | os.PathLike, config: BertConfig, checkpoint: Checkpoint | None = None):
    """Flax params of `BertEncoder(config)` from a Hugging Face BERT safetensors checkpoint."""
    ckpt = checkpoint or Checkpoint(checkpoint_dir)
    word = next((k for k in ckpt.names() if k.endswith("embeddings.word_embeddings.weight")), None)
    prefix = word[: -len("embeddings.word_embeddings.weight")] if word else ""
    shapes = param_shapes(BertEncoder(config))

    def take(path, leaf):
        shape = tuple(leaf.shape)
        names = _hf_name(prefix, path)
        if path[-1] == "kernel":  # torch Linear stores (out, in)
            return ckpt.take(names, shape[::-1]).T
        return ckpt.take(names, shape)

    flat = {path: take(path, leaf) for path, leaf in flatten_tree(shapes)}
    return unflatten_tree(flat)
