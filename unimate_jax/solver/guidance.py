"""Classifier-free guidance as a wrapper of any denoiser `velocity(params, x, t, cond, uncond)`.

    v_hat = v_u + s (v_c - v_u)
with the conditional and unconditional halves in ONE call of batch 2B (every array leaf of
`cond` repeated along its batch axis 0), so the guided sampler costs one forward per step.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def guided(velocity, params, cond, scale):
    """f(x, t) = v_u + scale (v_c - v_u); scale may be traced (one compile for every scale)."""
    cond2 = jax.tree.map(lambda a: jnp.concatenate([a, a], axis=0), cond)

    def f(x, t):
        b = x.shape[0]
        uncond = jnp.concatenate([jnp.zeros((b,), bool), jnp.ones((b,), bool)])
        v = velocity(params, jnp.concatenate([x, x], axis=0), t, cond2, uncond)
        v_c, v_u = v[:b], v[b:]
        return v_u + scale * (v_c - v_u)
    return f


def unconditional(velocity, params, cond):
    """f(x, t) with every row unconditional (the release samples so at guidance scale 1)."""
    def f(x, t):
        return velocity(params, x, t, cond, jnp.ones((x.shape[0],), bool))
    return f
