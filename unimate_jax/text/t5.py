"""T5 (v1.1 / FLAN-T5) encoder in Flax Linen: the paper's frozen text encoder.

Pre-LN transformer with RMS layer norm (scale only, no bias, no mean subtraction), attention
logits *not* scaled by 1/sqrt(d_kv) (T5 folds that into the init), a relative position bias
(bucketed, bidirectional) owned by the first block and shared by every block, a gated-GELU FFN
`wo(gelu_tanh(wi_0 x) * wi_1 x)` (v1.1; plain `wo(relu(wi x))` for original T5) and a final RMS
norm. Loads Hugging Face safetensors (`shared.weight` or `encoder.embed_tokens.weight`,
`encoder.block.N.layer.0.SelfAttention.q.weight`, ...); decoder tensors are ignored.
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Mapping

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from unimate_jax.text.bert import activation, masked_softmax_attention, param_shapes
from unimate_jax.text.checkpoint import Checkpoint, flatten_tree, unflatten_tree
from unimate_jax.text.errors import TextEncoderError

_HIGHEST = jax.lax.Precision.HIGHEST


@dataclasses.dataclass(frozen=True)
class T5Config:
    vocab_size: int
    d_model: int
    d_kv: int
    d_ff: int
    num_layers: int
    num_heads: int
    relative_attention_num_buckets: int = 32
    relative_attention_max_distance: int = 128
    layer_norm_epsilon: float = 1e-6
    feed_forward_proj: str = "relu"
    pad_token_id: int = 0

    @classmethod
    def from_hf(cls, config: Mapping[str, Any]) -> "T5Config":
        """From a Hugging Face `config.json` dict (model_type "t5")."""
        try:
            kwargs = {f.name: config[f.name] for f in dataclasses.fields(cls) if f.name in config}
            cfg = cls(**kwargs)
        except TypeError as e:
            raise TextEncoderError(f"T5 config.json is missing a field ({e})") from None
        activation(cfg.act_name)
        return cfg

    @property
    def is_gated(self) -> bool:
        return self.feed_forward_proj.split("-")[0] == "gated"

    @property
    def act_name(self) -> str:
        parts = self.feed_forward_proj.split("-")
        if len(parts) > 2 or (len(parts) == 2 and parts[0] != "gated"):
            raise TextEncoderError(
                f"T5 feed_forward_proj {self.feed_forward_proj!r} is not '<act>' or 'gated-<act>'")
        # Hugging Face maps "gated-gelu" to the tanh approximation (what T5 v1.1 was trained with).
        return "gelu_new" if parts == ["gated", "gelu"] else parts[-1]


def relative_position_buckets(length: int, num_buckets: int, max_distance: int) -> np.ndarray:
    """(L, L) int32 bucket of key position minus query position (bidirectional T5 scheme).

    Half the buckets per direction; within a direction the first half are exact offsets, the
    rest log-spaced up to `max_distance` (larger offsets share the last bucket).
    """
    pos = np.arange(length)
    rel = pos[None, :] - pos[:, None]
    half = num_buckets // 2
    buckets = (rel > 0).astype(np.int64) * half
    rel = np.abs(rel)
    max_exact = half // 2
    with np.errstate(divide="ignore"):
        large = max_exact + (
            np.log(np.maximum(rel, 1) / max_exact) / math.log(max_distance / max_exact) * (half - max_exact)
        ).astype(np.int64)
    large = np.minimum(large, half - 1)
    return (buckets + np.where(rel < max_exact, rel, large)).astype(np.int32)


class RMSNorm(nn.Module):
    """T5 layer norm: x / rms(x) * scale, statistics in float32."""

    epsilon: float

    @nn.compact
    def __call__(self, x):
        scale = self.param("scale", nn.initializers.ones, (x.shape[-1],))
        var = jnp.mean(jnp.square(x.astype(jnp.float32)), axis=-1, keepdims=True)
        return scale * (x * jax.lax.rsqrt(var + self.epsilon)).astype(x.dtype)


class T5Block(nn.Module):
    config: T5Config

    @nn.compact
    def __call__(self, x, mask, position_bias):
        c = self.config
        n, l, _ = x.shape
        dense = lambda f, name: nn.Dense(f, use_bias=False, precision=_HIGHEST, name=name)
        h = RMSNorm(c.layer_norm_epsilon, name="attention_norm")(x)
        split = lambda t: t.reshape(n, l, c.num_heads, c.d_kv)
        inner = c.num_heads * c.d_kv
        q, k, v = (split(dense(inner, name)(h)) for name in ("q", "k", "v"))
        ctx = masked_softmax_attention(q, k, v, mask, 1.0, bias=position_bias).reshape(n, l, inner)
        x = x + dense(c.d_model, "o")(ctx)
        h = RMSNorm(c.layer_norm_epsilon, name="ffn_norm")(x)
        act = activation(c.act_name)
        if c.is_gated:
            h = act(dense(c.d_ff, "wi_0")(h)) * dense(c.d_ff, "wi_1")(h)
        else:
            h = act(dense(c.d_ff, "wi")(h))
        return x + dense(c.d_model, "wo")(h)


class T5Encoder(nn.Module):
    """input_ids (N, L) int, mask (N, L) bool -> last hidden states (N, L, d_model)."""

    config: T5Config

    @nn.compact
    def __call__(self, input_ids, mask, token_type_ids=None):
        del token_type_ids  # T5 has none; accepted so both encoders share one call signature
        c = self.config
        length = input_ids.shape[1]
        x = nn.Embed(c.vocab_size, c.d_model, name="embed_tokens")(input_ids)
        buckets = relative_position_buckets(
            length, c.relative_attention_num_buckets, c.relative_attention_max_distance)
        table = nn.Embed(c.relative_attention_num_buckets, c.num_heads, name="relative_attention_bias")
        position_bias = jnp.transpose(table(jnp.asarray(buckets)), (2, 0, 1))[None]  # (1, H, L, L)
        mask = mask.astype(bool)
        for i in range(c.num_layers):
            x = T5Block(c, name=f"block_{i}")(x, mask, position_bias)
        return RMSNorm(c.layer_norm_epsilon, name="final_layer_norm")(x)


def _hf_name(path: tuple[str, ...]) -> tuple[str, ...]:
    """Hugging Face tensor names (aliases) of the Flax parameter at `path`."""
    mod = path[0]
    if mod == "embed_tokens":
        return ("encoder.embed_tokens.weight", "shared.weight")
    if mod == "relative_attention_bias":
        return ("encoder.block.0.layer.0.SelfAttention.relative_attention_bias.weight",)
    if mod == "final_layer_norm":
        return ("encoder.final_layer_norm.weight",)
    i = mod.split("_")[1]
    sub = {
        "attention_norm": "layer.0.layer_norm", "q": "layer.0.SelfAttention.q",
        "k": "layer.0.SelfAttention.k", "v": "layer.0.SelfAttention.v",
        "o": "layer.0.SelfAttention.o", "ffn_norm": "layer.1.layer_norm",
        "wi": "layer.1.DenseReluDense.wi", "wi_0": "layer.1.DenseReluDense.wi_0",
        "wi_1": "layer.1.DenseReluDense.wi_1", "wo": "layer.1.DenseReluDense.wo",
    }[path[1]]
    return (f"encoder.block.{i}.{sub}.weight",)


def load_params(checkpoint_dir: str | os.PathLike, config: T5Config, checkpoint: Checkpoint | None = None):
    """Flax params of `T5Encoder(config)` from a Hugging Face T5 safetensors checkpoint."""
    ckpt = checkpoint or Checkpoint(checkpoint_dir)
    shapes = param_shapes(T5Encoder(config))

    def take(path, leaf):
        shape = tuple(leaf.shape)
        if path[-1] == "kernel":  # torch Linear stores (out, in)
            return ckpt.take(_hf_name(path), shape[::-1]).T
        return ckpt.take(_hf_name(path), shape)

    return unflatten_tree({path: take(path, leaf) for path, leaf in flatten_tree(shapes)})
