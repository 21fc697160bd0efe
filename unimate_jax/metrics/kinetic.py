"""Kinetic features of a clip (Bailando / AIST++ `extract_kinetic_features`), the input of FID.

Per joint, three numbers from its world trajectory, with velocities and accelerations taken at
the clip's real frame rate (dt = 1 / fps) and averaged over a sliding window of +-2 steps:

- horizontal kinetic energy: mean over frames i = 1 .. T-1 of |v_i^horizontal|^2;
- vertical kinetic energy: mean over the same frames of (v_i^up)^2;
- energy expenditure: mean over the same frames of |a_i|.

v_i is the mean of the one-step velocities (p_k - p_{k-1}) / dt for k in [i-2, i+2] ∩ [1, T-1];
a_i the mean of (p_{k+1} - 2 p_k + p_{k-1}) / dt^2 for k in [i-2, i+2] ∩ [1, T-2]. Bailando
calls v^2 a kinetic energy (unit mass, no 1/2). Unlike the widely copied AIST++ helper, whose
`p_k - p_{k-1} / dt` precedence bug makes the "acceleration" depend on absolute position, the
acceleration here is the real second difference, so the feature is translation invariant.
"""
from __future__ import annotations

import numpy as np

from unimate_jax.errors import UnimateError


class KineticError(UnimateError, ValueError):
    """Bad kinetic-feature input: shapes, too few frames, NaN, a non-positive frame rate."""


def _window_mean(x: np.ndarray, first: int, frames: int, window: int) -> np.ndarray:
    """(frames, ...) windowed means: row i-1 averages x over k in [i - window, i + window].

    x holds one value per step k = first .. first + len(x) - 1; the window is clipped to those
    steps (Bailando skips out-of-range steps). Prefix sums make each window O(1).
    """
    last = first + x.shape[0] - 1
    i = np.arange(1, frames + 1)
    lo = np.maximum(i - window, first) - first
    hi = np.minimum(i + window, last) - first + 1
    csum = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)], axis=0)
    return (csum[hi] - csum[lo]) / (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))


def kinetic_features(positions, fps: float, *, up: int = 1, window: int = 2) -> np.ndarray:
    """(3 J,) kinetic features, ordered [E_h(0), E_v(0), X(0), E_h(1), ...] like Bailando's.

    Args:
      positions: (T, J, 3) world joint positions, T >= 3, in a length unit shared by the clips
        being compared (evaluation uses the canonical, diameter-scaled frame).
      fps: the clip's frame rate; velocities are per second.
      up: the vertical axis (1: y up).
      window: half-width of the sliding average (Bailando: 2).
    Returns:
      float64 (3 J,) vector: horizontal kinetic energy, vertical kinetic energy and energy
      expenditure of every joint, in (unit/s)^2, (unit/s)^2 and unit/s^2.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3:
        raise KineticError(f"positions must be (T, J, 3), got shape {pos.shape}")
    t = pos.shape[0]
    if t < 3:
        raise KineticError(f"kinetic features need at least 3 frames (an acceleration), got {t}")
    if not np.isfinite(pos).all():
        raise KineticError("positions contain NaN or inf values")
    if not (np.isfinite(fps) and fps > 0):
        raise KineticError(f"fps must be positive, got {fps}")
    if up not in (0, 1, 2):
        raise KineticError(f"up must be an axis 0, 1 or 2, got {up}")
    dt = 1.0 / float(fps)
    step = np.diff(pos, axis=0) / dt  # (T-1, J, 3): velocity of steps k = 1 .. T-1
    accel = np.diff(pos, n=2, axis=0) / (dt * dt)  # (T-2, J, 3): k = 1 .. T-2
    v = _window_mean(step, 1, t - 1, window)  # (T-1, J, 3) for i = 1 .. T-1
    a = _window_mean(accel, 1, t - 1, window)  # the i = T-1 window still holds k = T-2
    horizontal = [k for k in range(3) if k != up]
    e_h = np.mean(np.sum(v[..., horizontal] ** 2, axis=-1), axis=0)
    e_v = np.mean(v[..., up] ** 2, axis=0)
    expenditure = np.mean(np.linalg.norm(a, axis=-1), axis=0)
    return np.stack([e_h, e_v, expenditure], axis=-1).reshape(-1)
