"""Shared primitives with logical axis names: Dense, RMSNorm, two-layer MLP.

Params are float32 and annotated with Linen logical axes ("embed", "mlp", "heads", "kv",
"table", None) so that sharding rules in the config can map them to a mesh (FSDP / tensor);
with no rules set the annotations are inert.
"""
from __future__ import annotations

from typing import Any, Sequence

import flax.linen as nn
import jax.numpy as jnp

Dtype = Any


def dense(features, axes: Sequence[str | None], *, name: str, dtype: Dtype = jnp.float32,
          zero: bool = False, use_bias: bool = True, axis=-1) -> nn.Module:
    """A DenseGeneral with logically partitioned kernel/bias; `zero` gives zero-init (AdaLN-Zero)."""
    kinit = nn.initializers.zeros_init() if zero else nn.initializers.lecun_normal()
    out_axes = axes[-(len(features) if isinstance(features, tuple) else 1):]
    return nn.DenseGeneral(
        features, axis=axis, use_bias=use_bias, dtype=dtype, param_dtype=jnp.float32, name=name,
        kernel_init=nn.with_logical_partitioning(kinit, tuple(axes)),
        bias_init=nn.with_logical_partitioning(nn.initializers.zeros_init(), tuple(out_axes)))


class RMSNorm(nn.Module):
    """x / rms(x) over the last axis (float32 statistics), with an optional learned scale."""

    use_scale: bool = True
    axis_name: str | None = "embed"
    eps: float = 1e-6

    @nn.compact
    def __call__(self, x):
        x32 = x.astype(jnp.float32)
        y = x32 * jnp.reciprocal(jnp.sqrt(jnp.mean(x32 * x32, axis=-1, keepdims=True) + self.eps))
        if self.use_scale:
            scale = self.param("scale", nn.with_logical_partitioning(
                nn.initializers.ones_init(), (self.axis_name,)), (x.shape[-1],), jnp.float32)
            y = y * scale
        return y.astype(x.dtype)


class MLP(nn.Module):
    """Dense -> SiLU -> Dense (hidden = out unless given)."""

    features: int
    hidden: int | None = None
    dtype: Dtype = jnp.float32
    in_axis: str | None = None
    zero_out: bool = False

    @nn.compact
    def __call__(self, x):
        hidden = self.hidden or self.features
        h = dense(hidden, (self.in_axis, "mlp"), name="fc1", dtype=self.dtype)(x)
        return dense(self.features, ("mlp", "embed"), name="fc2", dtype=self.dtype,
                     zero=self.zero_out)(nn.silu(h))
