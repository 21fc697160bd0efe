"""Pure scaled-dot-product attention: an `xla` einsum path and a `fused` kernel path.

Layout is heads-major: q (*batch, H, Lq, Dh), k and v (*batch, H, Lk, Dh), with any number of
leading batch dims (the joint branch uses (B, T+1), the temporal one (B, J)). Both matmuls then
batch over contiguous leading axes; with the (*batch, L, H, Dh) layout of
`jax.nn.dot_product_attention`, XLA on CPU transposes the operands of every small batched dot and
the attention core ran 4-7x slower at this model's sizes (benchmarks/bench_sampling.py).
`bias` and `mask` broadcast to (*batch, H, Lq, Lk); mask is true where attention is allowed. The
mask is folded into one additive bias: in the sampler both are loop-invariant, so XLA computes the
sum once per call, not once per Euler step.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

IMPLS = ("xla", "fused")
_MASKED = -1e30  # finite: a fully masked row (e.g. an empty prompt) gives uniform weights, not NaN


def logit_bias(bias=None, mask=None):
    """The additive float32 logit bias of `bias` with `mask` folded in (None when neither)."""
    if mask is None:
        return None if bias is None else bias.astype(jnp.float32)
    return jnp.where(mask, 0.0 if bias is None else bias.astype(jnp.float32), _MASKED)


def _logits(q, k, bias):
    scale = q.shape[-1] ** -0.5
    logits = jnp.einsum("...hqd,...hkd->...hqk", q, k, preferred_element_type=jnp.float32) * scale
    return logits if bias is None else logits + bias


def attention_weights(q, k, bias=None, mask=None):
    """Softmax attention maps (*batch, H, Lq, Lk) in float32 (for notebooks and tests)."""
    return jax.nn.softmax(_logits(q, k, logit_bias(bias, mask)), axis=-1)


def attention(q, k, v, bias=None, mask=None, impl: str = "xla"):
    """softmax(q k^T / sqrt(Dh) + bias) v with masking; returns (*batch, H, Lq, Dh) in q.dtype.

    impl="xla" normalises after the value matmul (exp(l - max) v / sum exp(l - max)), which
    saves a pass over the (Lq, Lk) weights. impl="fused" calls `jax.nn.dot_product_attention`
    (XLA on CPU; on GPU jax may pick cuDNN), flattening the leading batch dims into one, as that
    API wants rank-4 (B, L, H, Dh) inputs.
    """
    bias = logit_bias(bias, mask)
    if impl == "xla":
        logits = _logits(q, k, bias)
        e = jnp.exp(logits - jnp.max(logits, axis=-1, keepdims=True))
        out = jnp.einsum("...hqk,...hkd->...hqd", e.astype(v.dtype), v,
                         preferred_element_type=jnp.float32)
        return (out / jnp.sum(e, axis=-1, keepdims=True)).astype(q.dtype)
    if impl != "fused":
        raise ValueError(f"attention impl {impl!r}; expected one of {IMPLS}")
    batch = q.shape[:-3]
    h, lq, dh = q.shape[-3:]
    lk = k.shape[-2]
    flat = lambda x: jnp.swapaxes(x.reshape((-1,) + x.shape[-3:]), 1, 2)  # -> (N, L, H, Dh)
    b4 = None if bias is None else jnp.broadcast_to(bias, batch + (h, lq, lk)).reshape(
        (-1, h, lq, lk)).astype(q.dtype)
    out = jax.nn.dot_product_attention(flat(q), flat(k), flat(v), bias=b4)
    return jnp.swapaxes(out, 1, 2).reshape(batch + (h, lq, dh))
