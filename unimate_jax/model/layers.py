"""Shared primitives with logical axis names: Dense, RMSNorm, two-layer MLP.

Params are float32 and annotated with Linen logical axes ("embed", "mlp", "heads", "kv",
"table", None) so that sharding rules in the config can map them to a mesh (FSDP / tensor);
with no rules set the annotations are inert.
"""
from __future__ import annotations

from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

Dtype = Any


class Dense(nn.Module):
    """y = x . W + b contracting `axis` of x; W has shape x.shape[axis] + features.

    Unlike `nn.DenseGeneral`, the kernel is created (and logically boxed) in its final shape, so
    multi-axis kernels such as q/k/v (embed, heads, kv) shard under logical-axis rules.
    """

    features: int | tuple[int, ...]
    axes: tuple[str | None, ...]
    axis: int | tuple[int, ...] = -1
    zero: bool = False
    use_bias: bool = True
    dtype: Dtype = jnp.float32

    @nn.compact
    def __call__(self, x):
        feats = self.features if isinstance(self.features, tuple) else (self.features,)
        contract = tuple(a % x.ndim for a in (self.axis if isinstance(self.axis, tuple) else (self.axis,)))
        in_shape = tuple(x.shape[a] for a in contract)
        n_in = len(in_shape)
        kinit = (nn.initializers.zeros_init() if self.zero else nn.initializers.lecun_normal(
            in_axis=tuple(range(n_in)), out_axis=tuple(range(n_in, n_in + len(feats)))))
        kernel = self.param("kernel", nn.with_logical_partitioning(kinit, tuple(self.axes)),
                            in_shape + feats, jnp.float32)
        # f32 accumulation and output: on CPUs with AMX this bf16 x bf16 -> f32 dot is the fast
        # oneDNN path (a bf16 output is not), and it is the usual mixed precision on GPUs.
        y = jax.lax.dot_general(x.astype(self.dtype), kernel.astype(self.dtype),
                                ((contract, tuple(range(n_in))), ((), ())),
                                preferred_element_type=jnp.float32).astype(self.dtype)
        if self.use_bias:
            bias = self.param("bias", nn.with_logical_partitioning(
                nn.initializers.zeros_init(), tuple(self.axes[n_in:])), feats, jnp.float32)
            y = y + bias.astype(self.dtype)
        return y


def dense(features, axes: Sequence[str | None], *, name: str, dtype: Dtype = jnp.float32,
          zero: bool = False, use_bias: bool = True, axis=-1) -> nn.Module:
    """A logically partitioned `Dense`; `zero` gives zero-init (AdaLN-Zero)."""
    return Dense(features, tuple(axes), axis=axis, zero=zero, use_bias=use_bias, dtype=dtype, name=name)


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
