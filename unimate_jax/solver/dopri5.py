"""Adaptive Dormand-Prince 5(4) integration in one `lax.while_loop`, stepping as torchdiffeq does.

The official UniMate sampler integrates the flow with torchdiffeq's `dopri5` over a grid of
saved times. To reproduce its samples (and its number of model evaluations) this solver follows
the same rules, which differ from diffrax's Dopri5 (diffrax clips the last step to the end time
and evaluates the vector field once more at the start):
  - initial step from Hairer's rule with exponent 1/5: two evaluations (t0 and t0 + h0);
  - a step of 6 evaluations (first-same-as-last), the stages at c = 1 evaluated just before
    the step end (the previous float32 value, torchdiffeq's `Perturb.PREV`);
  - error ratio = RMS over the whole state of err / (atol + rtol max(|y0|, |y1|)); a step is
    accepted when it is <= 1; next step = dt min(10, max(0.9 r^(-1/5), 0.2)), never shrinking
    after an accepted step;
  - steps are never shortened to land on a saved time: each saved time is read from the
    4th-order interpolant of the step that covers it, so the last step may end past the final
    time (for a flow whose velocity barely changes, far past it).
Evaluations = 2 + 6 (accepted + rejected). Time scalars and the error ratio are float32
(torchdiffeq keeps them in float64); the difference moves step ends by ~1e-7.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

# Dormand-Prince (Shampine) tableau: stage times, stage weights, the 5th-order solution (equal to
# the last stage row: first same as last), the error weights, and the mid-point weights of the
# dense output.
_C = (1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_E = (35 / 384 - 1951 / 21600, 0.0, 500 / 1113 - 22642 / 50085, 125 / 192 - 451 / 720,
      -2187 / 6784 + 12231 / 42400, 11 / 84 - 649 / 6300, -1.0 / 60.0)
_MID = (6025192743 / 30085553152 / 2, 0.0, 51252292925 / 65400821598 / 2,
        -2691868925 / 45128329728 / 2, 187940372067 / 1594534317056 / 2,
        -1776094331 / 19743644256 / 2, 11237099 / 235043384 / 2)
ORDER = 5
SAFETY, IFACTOR, DFACTOR = 0.9, 10.0, 0.2


@dataclasses.dataclass(frozen=True)
class Dopri5Stats:
    """Counters of one solve (jax scalars inside jit, ints after `device_get`)."""

    nfe: jax.Array          # vector-field evaluations
    accepted: jax.Array
    rejected: jax.Array
    t_end: jax.Array        # end of the last step (may lie past the last saved time)
    failed: jax.Array       # True when max_steps ran out before the last saved time


jax.tree_util.register_dataclass(
    Dopri5Stats, data_fields=["nfe", "accepted", "rejected", "t_end", "failed"], meta_fields=[])


def _rms(x):
    return jnp.sqrt(jnp.mean(jnp.square(x)))


def _wsum(ks, weights, dt):
    """sum_j k_j (w_j dt) over the stages, zero weights skipped.

    The terms are added in the order torch's CPU sum over a last axis of length <= 7 uses
    (0, 4, 5, 6, 1, 2, 3), so that eager evaluation rounds as torchdiffeq does (under jit XLA may
    fuse the products into multiply-adds). The error estimate is a near-cancelling sum: when it
    is near float32 rounding, rounding (and the model's own, which differs between torch and
    XLA) moves the step sizes, not the tolerance-scale accuracy of the result."""
    order = [0] + list(range(4, len(weights))) + list(range(1, min(4, len(weights))))
    total = None
    for j in order:
        if weights[j] == 0.0:
            continue
        term = ks[j] * (jnp.float32(weights[j]) * dt)
        total = term if total is None else total + term
    return total


_A_FULL = np.zeros((6, 7), np.float32)
for _i, _row in enumerate(_A):
    _A_FULL[_i, :len(_row)] = _row
_ORDER = (0, 4, 5, 6, 1, 2, 3)


def _wsum_traced(k_all, row, dt):
    """`_wsum` over all seven stage slots with traced weights (zero weights add exact zeros)."""
    total = k_all[_ORDER[0]] * (row[_ORDER[0]] * dt)
    for j in _ORDER[1:]:
        total = total + k_all[j] * (row[j] * dt)
    return total


def _interp_coeffs(y0, y1, ymid, f0, f1, dt):
    a = 2 * dt * (f1 - f0) - 8 * (y1 + y0) + 16 * ymid
    b = dt * (5 * f0 - 3 * f1) + 18 * y0 + 14 * y1 - 32 * ymid
    c = dt * (f1 - 4 * f0) - 11 * y0 - 5 * y1 + 16 * ymid
    return (y0, dt * f0, c, b, a)


def _interp_eval(coeffs, t0, t1, t):
    x = (t - t0) / (t1 - t0)
    total = coeffs[0] + x * coeffs[1]
    power = x
    for c in coeffs[2:]:
        power = power * x
        total = total + power * c
    return total


def initial_step(f, t0, y0, f0, rtol, atol):
    """Hairer's starting step (one extra evaluation, at t0 + h0)."""
    scale = atol + jnp.abs(y0) * rtol
    d0 = _rms(y0 / scale)
    d1 = _rms(f0 / scale)
    small = (d0 < 1e-5) | (d1 < 1e-5)
    h0 = jnp.where(small, jnp.float32(1e-6), 0.01 * d0 / jnp.where(small, 1.0, d1))
    y1 = y0 + h0 * f0
    f1 = f(t0 + h0, y1)
    d2 = _rms((f1 - f0) / scale) / h0
    tiny = (d1 <= 1e-15) & (d2 <= 1e-15)
    h1 = jnp.where(tiny, jnp.maximum(jnp.float32(1e-6), h0 * 1e-3),
                   (0.01 / jnp.maximum(jnp.maximum(d1, d2), 1e-30)) ** (1.0 / ORDER))
    return jnp.minimum(100 * h0, h1)


def dopri5(f: Callable, y0, ts, *, rtol: float = 1e-3, atol: float = 1e-6, max_steps: int = 4096):
    """Integrates dy/dt = f(t, y) from ts[0] and returns (ys, stats).

    `f(t, y)` takes a float32 scalar time and an array like `y0`; `ts` (N,) increasing saved
    times; `ys` (N, *y0.shape) with ys[0] = y0. Traceable: call it inside `jax.jit`."""
    y0 = jnp.asarray(y0, jnp.float32)
    ts = jnp.asarray(ts, jnp.float32)
    n = ts.shape[0]
    rtol, atol = jnp.float32(rtol), jnp.float32(atol)
    t_start = ts[0]
    f0 = f(t_start, y0)
    dt0 = initial_step(f, t_start, y0, f0, rtol, atol)
    out = jnp.zeros((n,) + y0.shape, jnp.float32).at[0].set(y0)
    coeffs0 = (y0,) * 5

    def step(carry):
        y, fy, _t0, t1, dt, _coeffs, out, i, accepted, rejected = carry
        ts0 = t1                      # this step starts where the last accepted one ended
        te = ts0 + dt
        t_before_end = jnp.nextafter(te, jnp.float32(-jnp.inf))
        # The six stages run as one scan so the vector field (the denoiser) is traced once per
        # step, not six times; a stage's not-yet-computed k's enter its sum with weight 0.
        k_all = jnp.zeros((7,) + y.shape, jnp.float32).at[0].set(fy)

        def stage(carry, i):
            k_all, _ = carry
            row = jnp.asarray(_A_FULL)[i]
            yi = y + _wsum_traced(k_all, row, dt)
            c = jnp.asarray(_C, jnp.float32)[i]
            ti = jnp.where(c == 1.0, t_before_end, ts0 + c * dt)
            return (k_all.at[i + 1].set(f(ti, yi)), yi), None

        (k_all, y_new), _ = jax.lax.scan(stage, (k_all, y), jnp.arange(6))
        ks = [k_all[j] for j in range(7)]  # y_new: the last stage's input, the 5th-order solution
        err = _wsum(ks, _E, dt)
        tol = atol + rtol * jnp.maximum(jnp.abs(y), jnp.abs(y_new))
        ratio = _rms(err / tol)
        accept = ratio <= 1.0
        factor = jnp.minimum(IFACTOR, jnp.maximum(SAFETY / ratio ** (1.0 / ORDER),
                                                  jnp.where(ratio < 1.0, 1.0, DFACTOR)))
        dt_next = jnp.where(ratio == 0.0, dt * IFACTOR, dt * factor)
        ymid = y + _wsum(ks, _MID, dt)
        new_coeffs = _interp_coeffs(y, y_new, ymid, ks[0], ks[-1], dt)
        keep = lambda a, b: jnp.where(accept, a, b)
        coeffs = tuple(keep(a, b) for a, b in zip(new_coeffs, _coeffs))
        y_next, f_next = keep(y_new, y), keep(ks[-1], fy)
        t0_next, t1_next = ts0, keep(te, ts0)

        # Saved times now covered by [t0_next, t1_next] are read from this step's interpolant.
        def save_cond(c):
            j, _ = c
            return (j < n) & (ts[jnp.minimum(j, n - 1)] <= t1_next) & accept

        def save_body(c):
            j, o = c
            return j + 1, o.at[j].set(_interp_eval(coeffs, t0_next, t1_next, ts[j]))

        i, out = jax.lax.while_loop(save_cond, save_body, (i, out))
        return (y_next, f_next, t0_next, t1_next, dt_next, coeffs, out, i,
                accepted + accept.astype(jnp.int32), rejected + (~accept).astype(jnp.int32))

    def cond(carry):
        i, accepted, rejected = carry[7], carry[8], carry[9]
        return (i < n) & (accepted + rejected < max_steps)

    init = (y0, f0, t_start, t_start, dt0, coeffs0, out, jnp.int32(1), jnp.int32(0), jnp.int32(0))
    y, _, _, t_end, _, _, out, i, accepted, rejected = jax.lax.while_loop(cond, step, init)
    stats = Dopri5Stats(nfe=2 + 6 * (accepted + rejected), accepted=accepted, rejected=rejected,
                        t_end=t_end, failed=i < n)
    return out, stats


def stats_to_dict(stats: Dopri5Stats) -> dict:
    """Host-side counters as Python numbers."""
    s = jax.device_get(stats)
    return {"nfe": int(s.nfe), "accepted": int(s.accepted), "rejected": int(s.rejected),
            "t_end": float(s.t_end), "failed": bool(np.asarray(s.failed))}
