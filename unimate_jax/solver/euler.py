"""Euler integration over a time grid in one `lax.scan`, with held values (the replacement update).

  x_{k+1} = x_k + (t_{k+1} - t_k) f(x_k, t_k)
Held values (keyframes, in-betweening, editing, expansion) ride the linear path of the flow: the
held entries of x are set to (1 - t) x0 + t x_known at t_0 and after every step, so the output
(t = 1) equals x_known there exactly. This is both the paper family's known-value sampler and
the release's replacement-style sampler.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def linear_pin(x0, known, mask):
    """pin(x, t): x with the `mask`ed entries on the line from x0 (t = 0) to `known` (t = 1);
    known and mask broadcast to x."""
    known = jnp.asarray(known, jnp.float32)
    mask = jnp.asarray(mask, bool)

    def pin(x, t):
        return jnp.where(mask, (1.0 - t) * x0 + t * known, x)
    return pin


def euler(f, x0, ts, pin=None):
    """x at ts[-1] from x0 at ts[0]: len(ts) - 1 Euler steps of dx/dt = f(x, t) (traceable).

    ts: (N + 1,) float32 times (a traced array: one compile for every grid of that length);
    pin: optional `linear_pin` applied at ts[0] and after every step."""
    ts = jnp.asarray(ts, jnp.float32)
    x = jnp.asarray(x0, jnp.float32)
    if pin is not None:
        x = pin(x, ts[0])

    def step(x, k):
        t0, t1 = ts[k], ts[k + 1]
        x = x + (t1 - t0) * f(x, t0)
        return (x if pin is None else pin(x, t1)), None

    x, _ = jax.lax.scan(step, x, jnp.arange(ts.shape[0] - 1))
    return x
