"""Pure scaled-dot-product attention: an `xla` einsum reference and a `fused` kernel path.

Layout follows `jax.nn.dot_product_attention`: q (*batch, Lq, H, Dh), k and v (*batch, Lk, H, Dh),
with any number of leading batch dims (the joint branch uses (B, T+1), the temporal one (B, J)).
`bias` and `mask` broadcast to (*batch, H, Lq, Lk); mask is true where attention is allowed.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

IMPLS = ("xla", "fused")


def _logits(q, k, bias, mask):
    scale = q.shape[-1] ** -0.5
    logits = jnp.einsum("...qhd,...khd->...hqk", q, k, preferred_element_type=jnp.float32) * scale
    if bias is not None:
        logits = logits + bias.astype(jnp.float32)
    if mask is not None:
        # Finite fill: a fully masked row (e.g. an empty prompt) gives uniform weights, not NaN.
        logits = jnp.where(mask, logits, -1e30)
    return logits


def attention_weights(q, k, bias=None, mask=None):
    """Softmax attention maps (*batch, H, Lq, Lk) in float32 (for notebooks and tests)."""
    return jax.nn.softmax(_logits(q, k, bias, mask), axis=-1)


def attention(q, k, v, bias=None, mask=None, impl: str = "xla"):
    """softmax(q k^T / sqrt(Dh) + bias) v with masking; returns (*batch, Lq, H, Dh) in q.dtype.

    impl="fused" calls `jax.nn.dot_product_attention` (XLA on CPU; on GPU jax may pick cuDNN),
    flattening the leading batch dims into one, as that API wants rank-4 inputs.
    """
    if impl == "xla":
        w = attention_weights(q, k, bias, mask)
        return jnp.einsum("...hqk,...khd->...qhd", w.astype(v.dtype), v).astype(q.dtype)
    if impl != "fused":
        raise ValueError(f"attention impl {impl!r}; expected one of {IMPLS}")
    batch = q.shape[:-3]
    lq, h, dh = q.shape[-3:]
    lk = k.shape[-3]
    flat = lambda x: x.reshape((-1,) + x.shape[-3:])
    full = batch + (h, lq, lk)
    b4 = None if bias is None else jnp.broadcast_to(bias, full).reshape((-1, h, lq, lk)).astype(q.dtype)
    m4 = None if mask is None else jnp.broadcast_to(mask, full).reshape((-1, h, lq, lk))
    out = jax.nn.dot_product_attention(flat(q), flat(k), flat(v), bias=b4, mask=m4)
    return out.reshape(batch + (lq, h, dh))
