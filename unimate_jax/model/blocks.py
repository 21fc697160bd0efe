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
from unimate_jax.model.options import option
from unimate_jax.model.rope import rotate, rotate_segments

ACT = ("batch", "frames", "joints", "embed")


class MultiHeadAttention(nn.Module):
    """Projections + QK-norm (RMSNorm per head on q and k) + optional RoPE + `attention`."""

    num_heads: int
    d_model: int
    impl: str = "xla"
    dtype: Dtype = jnp.float32
    zero_out: bool = False
    qk_norm: bool = True
    pairing: str = "interleaved"   # RoPE channel pairing (rope.rotate)

    @nn.compact
    def __call__(self, x_q, x_kv, angles_q=None, angles_k=None, bias=None, mask=None,
                 return_attention: bool = False, x_v=None):
        """x_v: the value input when it differs from the key input (default x_kv). Angles are
        arrays, or tuples of arrays rotating consecutive channel blocks (`rotate_segments`)."""
        hd = self.d_model // self.num_heads
        # (..., L, d) -> (..., H, L, Dh): heads-major, the layout `attention` runs fastest in.
        proj = lambda name, x: jnp.swapaxes(dense((self.num_heads, hd), ("embed", "heads", "kv"), name=name,
                                                  dtype=self.dtype)(x), -2, -3)
        q, k = proj("query", x_q), proj("key", x_kv)
        v = proj("value", x_kv if x_v is None else x_v)
        if self.qk_norm:
            q = RMSNorm(axis_name="kv", name="q_norm")(q)
            k = RMSNorm(axis_name="kv", name="k_norm")(k)
        if isinstance(angles_q, tuple):
            q = rotate_segments(q, angles_q, self.pairing)
            k = rotate_segments(k, angles_k, self.pairing)
        elif angles_q is not None:
            q, k = rotate(q, angles_q, self.pairing), rotate(k, angles_k, self.pairing)
        if return_attention:
            self.sow("intermediates", "attention", attention_weights(q, k, bias, mask))
        out = attention(q, k, v, bias=bias, mask=mask, impl=self.impl)
        return dense(self.d_model, ("heads", "kv", "embed"), axis=(-3, -1), name="out",
                     dtype=self.dtype, zero=self.zero_out)(out)


class SwiGLU(nn.Module):
    d_model: int
    hidden: int
    dtype: Dtype = jnp.float32
    use_bias: bool = False

    @nn.compact
    def __call__(self, x):
        b_ = self.use_bias
        a = dense(self.hidden, ("embed", "mlp"), name="w1", dtype=self.dtype, use_bias=b_)(x)
        b = dense(self.hidden, ("embed", "mlp"), name="w3", dtype=self.dtype, use_bias=b_)(x)
        return dense(self.d_model, ("mlp", "embed"), name="w2", dtype=self.dtype, use_bias=b_)(nn.silu(a) * b)


class AdaLNZero(nn.Module):
    """Wraps a sublayer f: z + alpha(c) * f((1 + gamma(c)) * RMSNorm(z) + beta(c))."""

    d_model: int
    dtype: Dtype = jnp.float32
    norm_weights: bool = False   # learned RMSNorm scale
    act: str = "none"            # activation of c before W_c
    gated: bool = True           # False: z + f(RMSNorm(z)), no modulation (ungated text stage)

    @nn.compact
    def __call__(self, z, c, f):
        h = RMSNorm(use_scale=self.norm_weights, name="norm")(z)
        if not self.gated:
            return nn.with_logical_constraint(z + f(h).astype(z.dtype), ACT)
        alpha, beta, gamma = AdaLNModulation(self.d_model, 3, dtype=self.dtype, act=self.act, name="adaln")(c)
        h = modulate(h, beta, gamma)
        return nn.with_logical_constraint(z + gate(f(h), alpha), ACT)


class TADiTBlock(nn.Module):
    """One block. Inputs:

      z (B, F, J, d), c (B, d), joint_angles (B, J, Dh/2) or None, time_angles (F, Dh/2),
      hops/relations (B, J, J), joint_mask (B, J), frame_valid (B, F),
      text_ctx (B, L, d) and text_mask (B, L) (used by the cross_attention variant).
    With attention_layout "full", joint_angles is the tuple of per-token angle blocks
    ((B, F*J, Dh/4) Spec-RoPE, (F*J, Dh/4) temporal) and time_angles is unused.
    """

    config: Any  # the model section
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, z, c, joint_angles, time_angles, hops, relations, joint_mask, frame_valid,
                 text_ctx, text_mask, return_attention: bool = False):
        cfg = self.config
        d, h = cfg.d_model, cfg.num_heads
        pairing = option(cfg, "rope_pairing")
        mha = lambda name: MultiHeadAttention(h, d, impl=cfg.attention_impl, dtype=self.dtype,
                                              pairing=pairing, name=name)
        sublayer = lambda name, gated=True: AdaLNZero(
            d, self.dtype, norm_weights=option(cfg, "norm_weights"), act=option(cfg, "adaln_act"),
            gated=gated, name=name)
        b, f, j, _ = z.shape

        if option(cfg, "attention_layout") == "full":
            # One attention over all (frame, joint) tokens; a key is valid when both are.
            kmask = (frame_valid[:, :, None] & joint_mask[:, None, :]).reshape(b, 1, 1, f * j)

            def full_attn(x):
                xf = x.reshape(b, f * j, d)
                out = mha("full_attn")(xf, xf, joint_angles, joint_angles, mask=kmask,
                                       return_attention=return_attention)
                return out.reshape(b, f, j, d)

            z = sublayer("full")(z, c, full_attn)
        else:
            bias = None
            if cfg.use_graph_bias:
                bias = GraphBias(h, cfg.d_e, cfg.max_hops, style=option(cfg, "graph_bias_style"),
                                 num_relations=option(cfg, "num_relations"),
                                 name="graph_bias")(hops, relations)[:, None]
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

            z = sublayer("joint")(z, c, joint_attn)
            z = sublayer("temporal")(z, c, temporal_attn)
        if cfg.text_conditioning == "cross_attention":
            def cross_attn(x):
                out = mha("text_attn")(x.reshape(b, f * j, d), text_ctx, mask=text_mask[:, None, None, :],
                                      return_attention=return_attention)
                return out.reshape(b, f, j, d)
            z = sublayer("text", option(cfg, "text_attn_gated"))(z, c, cross_attn)
        ffn = SwiGLU(d, cfg.ffn_dim, self.dtype, use_bias=option(cfg, "swiglu_bias"), name="swiglu")
        z = sublayer("ffn")(z, c, ffn)
        return z


class AttentionPool(nn.Module):
    """Set Transformer's PMA: n_q learned queries attend (4 heads) to the rest-pose tokens, with
    pre-RMSNorm residual attention and SwiGLU, then mean over queries, RMSNorm and a projection.

    (B, J, d) tokens, (B, J) mask -> (B, d). The released checkpoints' c_topo (topo_style="pma").
    """

    d_model: int
    n_q: int
    num_heads: int = 4
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, tokens, joint_mask):
        d = self.d_model
        queries = self.param("queries", nn.with_logical_partitioning(
            nn.initializers.normal(stddev=0.02), (None, "embed")), (self.n_q, d), jnp.float32)
        q = jnp.broadcast_to(queries.astype(self.dtype), (tokens.shape[0],) + queries.shape)
        kv = RMSNorm(name="norm_kv")(tokens)
        att = MultiHeadAttention(self.num_heads, d, dtype=self.dtype, qk_norm=False, name="attn")(
            RMSNorm(name="norm_q")(q), kv, mask=joint_mask[:, None, None, :])
        q = q + att
        q = q + SwiGLU(d, 2 * d, self.dtype, use_bias=True, name="swiglu")(RMSNorm(name="norm_ff")(q))
        pooled = RMSNorm(name="norm_out")(q.astype(jnp.float32).mean(axis=1))
        return dense(d, ("embed", "mlp"), name="out", dtype=self.dtype)(pooled).astype(jnp.float32)
