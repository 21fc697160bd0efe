"""Global conditioning c = c_tau + c_text + c_topo and its AdaLN-Zero injection (appendix B.2).

- c_tau  = MLP(PE(tau)), sinusoidal PE of the flow time;
- c_text = masked mean of the linearly projected text tokens, or a learned null embedding where
  `drop_text` (classifier-free guidance);
- c_topo = mean over n_q learnable queries cross-attending to the skeleton tokens (Sec. 3.2);
- AdaLN-Zero: (alpha, beta, gamma) = W_c c, zero-initialised.
"""
from __future__ import annotations

import math

import flax.linen as nn
import jax.numpy as jnp

from unimate_jax.model.layers import MLP, Dtype, dense


def timestep_embedding(tau, dim: int, max_period: float = 10000.0, scale: float = 1000.0):
    """(B,) flow time in [0, 1] -> (B, dim) sinusoidal PE.

    tau is scaled by 1000 first (as DDPM-style timesteps) so the highest frequencies resolve the
    unit interval instead of barely moving over it.
    """
    half = dim // 2
    freqs = jnp.exp(-math.log(max_period) * jnp.arange(half, dtype=jnp.float32) / half)
    args = (scale * tau.astype(jnp.float32))[:, None] * freqs[None, :]
    emb = jnp.concatenate([jnp.cos(args), jnp.sin(args)], axis=-1)
    if dim % 2:
        emb = jnp.pad(emb, ((0, 0), (0, 1)))
    return emb


class TimestepEmbedder(nn.Module):
    """c_tau = MLP(PE(scale * tau)) with a `freq_dim`-wide PE (0 -> d_model)."""

    d_model: int
    dtype: Dtype = jnp.float32
    freq_dim: int = 0
    scale: float = 1000.0

    @nn.compact
    def __call__(self, tau):
        pe = timestep_embedding(tau, self.freq_dim or self.d_model, scale=self.scale)
        return MLP(self.d_model, dtype=self.dtype, name="mlp")(pe)


class TextConditioner(nn.Module):
    """Projects text tokens to d; CFG-drops them to a learned null embedding.

    Returns (c_text (B, d), tokens (B, L, d), mask (B, L)); dropped rows get the null embedding
    as their pooled vector and as a single valid context token (for the cross-attention variant).
    """

    d_model: int
    dtype: Dtype = jnp.float32
    null_style: str = "learned"   # "learned" | "zero" | "learned_raw" (see model/options.py)

    @nn.compact
    def __call__(self, text_tokens, text_mask, drop_text):
        if self.null_style != "learned":
            return self._raw_null(text_tokens, text_mask, drop_text)
        tokens = dense(self.d_model, (None, "embed"), name="proj", dtype=self.dtype)(text_tokens)
        null = self.param("null", nn.with_logical_partitioning(
            nn.initializers.normal(stddev=0.02), ("embed",)), (self.d_model,), jnp.float32)
        w = text_mask.astype(jnp.float32)[..., None]
        pooled = (tokens.astype(jnp.float32) * w).sum(1) / jnp.maximum(w.sum(1), 1.0)
        drop = drop_text[:, None]
        c_text = jnp.where(drop, null[None, :], pooled)
        first = jnp.arange(tokens.shape[1]) == 0
        tokens = jnp.where(drop[..., None], null.astype(tokens.dtype), tokens)
        mask = jnp.where(drop, first[None, :], text_mask)
        return c_text, tokens, mask

    def _raw_null(self, text_tokens, text_mask, drop_text):
        """The null text in the encoder's space: a dropped row's first raw token becomes zeros
        ("zero") or a learned raw vector ("learned_raw") and is its only valid token; then the
        projection (so a zeroed pooled vector still contributes the projection's bias)."""
        raw_dim = text_tokens.shape[-1]
        if self.null_style == "zero":
            null = jnp.zeros((raw_dim,), text_tokens.dtype)
        else:
            null = self.param("null_raw", nn.with_logical_partitioning(
                nn.initializers.normal(stddev=raw_dim ** -0.5), (None,)), (raw_dim,), jnp.float32)
        drop = drop_text[:, None]
        first = jnp.arange(text_tokens.shape[1]) == 0
        head = jnp.where(drop, null.astype(text_tokens.dtype)[None, :], text_tokens[:, 0])
        raw = jnp.concatenate([head[:, None], text_tokens[:, 1:]], axis=1)
        mask = jnp.where(drop, first[None, :], text_mask)
        tokens = dense(self.d_model, (None, "embed"), name="proj", dtype=self.dtype)(raw)
        w = mask.astype(jnp.float32)[..., None]
        pooled = (tokens.astype(jnp.float32) * w).sum(1) / jnp.maximum(w.sum(1), 1.0)
        return pooled, tokens, mask


class TopologyConditioner(nn.Module):
    """Attention pooling: H = softmax((Q W_q)(T W_k)^T / sqrt(d)) T W_v; c_topo = mean_q H."""

    d_model: int
    n_q: int
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, skel_tokens, joint_mask):
        queries = self.param("queries", nn.with_logical_partitioning(
            nn.initializers.normal(stddev=0.02), (None, "embed")), (self.n_q, self.d_model), jnp.float32)
        q = dense(self.d_model, ("embed", "mlp"), name="W_q", dtype=self.dtype, use_bias=False)(queries)
        k = dense(self.d_model, ("embed", "mlp"), name="W_k", dtype=self.dtype, use_bias=False)(skel_tokens)
        v = dense(self.d_model, ("embed", "mlp"), name="W_v", dtype=self.dtype, use_bias=False)(skel_tokens)
        logits = jnp.einsum("qd,bjd->bqj", q, k, preferred_element_type=jnp.float32) / math.sqrt(self.d_model)
        logits = jnp.where(joint_mask[:, None, :], logits, -1e30)
        weights = nn.softmax(logits, axis=-1)
        self.sow("intermediates", "topo_attention", weights)
        h = jnp.einsum("bqj,bjd->bqd", weights.astype(v.dtype), v)
        return h.astype(jnp.float32).mean(axis=1)


class AdaLNModulation(nn.Module):
    """(B, d) c -> `count` zero-initialised (B, d) vectors (e.g. alpha, beta, gamma)."""

    d_model: int
    count: int = 3
    dtype: Dtype = jnp.float32
    act: str = "none"   # "silu": W_c silu(c), as DiT and the released checkpoints

    @nn.compact
    def __call__(self, c):
        if self.act == "silu":
            c = nn.silu(c)
        out = dense((self.count, self.d_model), ("embed", None, "mlp"), name="W_c",
                    dtype=self.dtype, zero=True)(c)
        return tuple(out[:, i] for i in range(self.count))


def modulate(x, shift, scale):
    """(1 + scale) * x + shift with (B, d) modulation broadcast over the token axes of x."""
    extra = x.ndim - shift.ndim
    shape = shift.shape[:1] + (1,) * extra + shift.shape[1:]
    return x * (1 + scale.reshape(shape).astype(x.dtype)) + shift.reshape(shape).astype(x.dtype)


def gate(x, alpha):
    extra = x.ndim - alpha.ndim
    return x * alpha.reshape(alpha.shape[:1] + (1,) * extra + alpha.shape[1:]).astype(x.dtype)
