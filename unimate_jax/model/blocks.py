"""Skeletal-temporal transformer block (paper Sec. 3.2): joint attention, temporal attention,
(optional text cross-attention), SwiGLU FFN, each wrapped in AdaLN-Zero:

    h' = h + alpha(c) * f((1 + gamma(c)) * RMSNorm(h) + beta(c)).

Z has shape (B, F, J, d) with F = T + 1 (skeleton slot first). The joint branch sees the
kinematic graph (graph bias, Spec-RoPE); the temporal branch sees only frame indices (1-D RoPE).
"""
from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax.numpy as jnp

from unimate_jax.model.attention import attention, attention_weights
from unimate_jax.model.bias import GraphBias
from unimate_jax.model.conditioning import AdaLNModulation, gate, modulate
from unimate_jax.model.layers import Dtype, RMSNorm, dense
from unimate_jax.model.rope import rotate

ACT = ("batch", "frames", "joints", "embed")


class MultiHeadAttention(nn.Module):
    """Projections + QK-norm (RMSNorm per head on q and k) + optional RoPE + `attention`."""

    num_heads: int
    d_model: int
    impl: str = "xla"
    dtype: Dtype = jnp.float32
    zero_out: bool = False

    @nn.compact
    def __call__(self, x_q, x_kv, angles_q=None, angles_k=None, bias=None, mask=None,
                 return_attention: bool = False):
        hd = self.d_model // self.num_heads
        # (..., L, d) -> (..., H, L, Dh): heads-major, the layout `attention` runs fastest in.
        proj = lambda name, x: jnp.swapaxes(dense((self.num_heads, hd), ("embed", "heads", "kv"), name=name,
                                                  dtype=self.dtype)(x), -2, -3)
        q, k, v = proj("query", x_q), proj("key", x_kv), proj("value", x_kv)
        q = RMSNorm(axis_name="kv", name="q_norm")(q)
        k = RMSNorm(axis_name="kv", name="k_norm")(k)
        if angles_q is not None:
            q, k = rotate(q, angles_q), rotate(k, angles_k)
        if return_attention:
            self.sow("intermediates", "attention", attention_weights(q, k, bias, mask))
        out = attention(q, k, v, bias=bias, mask=mask, impl=self.impl)
        return dense(self.d_model, ("heads", "kv", "embed"), axis=(-3, -1), name="out",
                     dtype=self.dtype, zero=self.zero_out)(out)


class SwiGLU(nn.Module):
    d_model: int
    hidden: int
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, x):
        a = dense(self.hidden, ("embed", "mlp"), name="w1", dtype=self.dtype, use_bias=False)(x)
        b = dense(self.hidden, ("embed", "mlp"), name="w3", dtype=self.dtype, use_bias=False)(x)
        return dense(self.d_model, ("mlp", "embed"), name="w2", dtype=self.dtype, use_bias=False)(nn.silu(a) * b)


class AdaLNZero(nn.Module):
    """Wraps a sublayer f: z + alpha(c) * f((1 + gamma(c)) * RMSNorm(z) + beta(c))."""

    d_model: int
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, z, c, f):
        alpha, beta, gamma = AdaLNModulation(self.d_model, 3, dtype=self.dtype, name="adaln")(c)
        h = modulate(RMSNorm(use_scale=False, name="norm")(z), beta, gamma)
        return nn.with_logical_constraint(z + gate(f(h), alpha), ACT)


class TADiTBlock(nn.Module):
    """One block. Inputs:

      z (B, F, J, d), c (B, d), joint_angles (B, J, Dh/2) or None, time_angles (F, Dh/2),
      hops/relations (B, J, J), joint_mask (B, J), frame_valid (B, F),
      text_ctx (B, L, d) and text_mask (B, L) (used by the cross_attention variant).
    """

    config: Any  # the model section
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, z, c, joint_angles, time_angles, hops, relations, joint_mask, frame_valid,
                 text_ctx, text_mask, return_attention: bool = False):
        cfg = self.config
        d, h = cfg.d_model, cfg.num_heads
        mha = lambda name: MultiHeadAttention(h, d, impl=cfg.attention_impl, dtype=self.dtype, name=name)

        bias = None
        if cfg.use_graph_bias:
            bias = GraphBias(h, cfg.d_e, cfg.max_hops, name="graph_bias")(hops, relations)[:, None]
        jmask = joint_mask[:, None, None, None, :]           # padded joints are never keys
        ja = None if joint_angles is None else joint_angles[:, None]

        def joint_attn(x):
            return mha("joint_attn")(x, x, ja, ja, bias=bias, mask=jmask, return_attention=return_attention)

        def temporal_attn(x):
            xt = jnp.swapaxes(x, 1, 2)                       # (B, J, F, d)
            tmask = frame_valid[:, None, None, None, :]
            out = mha("temporal_attn")(xt, xt, time_angles, time_angles, mask=tmask,
                                      return_attention=return_attention)
            return jnp.swapaxes(out, 1, 2)

        z = AdaLNZero(d, self.dtype, name="joint")(z, c, joint_attn)
        z = AdaLNZero(d, self.dtype, name="temporal")(z, c, temporal_attn)
        if cfg.text_conditioning == "cross_attention":
            def cross_attn(x):
                b, f, j, _ = x.shape
                out = mha("text_attn")(x.reshape(b, f * j, d), text_ctx, mask=text_mask[:, None, None, :],
                                      return_attention=return_attention)
                return out.reshape(b, f, j, d)
            z = AdaLNZero(d, self.dtype, name="text")(z, c, cross_attn)
        z = AdaLNZero(d, self.dtype, name="ffn")(z, c, SwiGLU(d, cfg.ffn_dim, self.dtype, name="swiglu"))
        return z
