"""Rotation conversions: quaternions, matrices, 6-D, axis-angle and Euler angles.

Conventions (see docs/internals.md): quaternions are (w, x, y, z), Hamilton product, active
rotations acting on column vectors (`x_parent = R @ x_child`). Every function broadcasts over
leading dimensions and is array-generic: it runs on `jax.numpy` when any argument is a JAX array
(including tracers under `jit`/`grad`) and on numpy otherwise. JAX is looked up in
`sys.modules`, never imported here, so numpy users do not pay for it. Floating dtypes are kept;
integer input becomes float64 (numpy) or JAX's default float.

6-D layout (Zhou et al. 2019): `(..., 6) = [col0, col1]`, the first two COLUMNS of the matrix
(`R[..., :, 0]` then `R[..., :, 1]`); `rot6d_to_matrix` rebuilds R by Gram-Schmidt.

Euler angles follow BVH: `order` is the channel order in the file (e.g. "ZXY") and the rotation
is intrinsic, `R = R_first @ R_second @ R_third`, the same as scipy's uppercase orders.
"""
from __future__ import annotations

import importlib
import math
import sys

import numpy as np

from unimate_jax.errors import UnimateError

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}


class RotationError(UnimateError, ValueError):
    """Bad rotation input: unknown Euler order, wrong trailing shape."""


# ----------------------------------------------------------------------------- array module
def array_module(*arrays):
    """`jax.numpy` if any argument is a JAX array (or tracer), else numpy; never imports JAX."""
    jax = sys.modules.get("jax")
    if jax is not None:
        array_type = getattr(jax, "Array", None)
        if array_type is not None and any(isinstance(a, array_type) for a in arrays):
            return importlib.import_module("jax.numpy")
    return np


def _float(x, xp):
    x = xp.asarray(x)
    if not xp.issubdtype(x.dtype, xp.floating):
        x = x.astype(np.float64 if xp is np else xp.result_type(float))
    return x


def _check_last(x, shape: tuple[int, ...], what: str):
    if tuple(x.shape[x.ndim - len(shape):]) != shape or x.ndim < len(shape):
        raise RotationError(f"{what} must have trailing shape {shape}, got {tuple(x.shape)}")


def _safe_rsqrt(sq, eps, xp):
    """1/sqrt(max(sq, eps^2)): finite value and gradient at zero."""
    return 1.0 / xp.sqrt(xp.maximum(sq, eps * eps))


# ----------------------------------------------------------------------------- quaternions
def quat_mul(a, b):
    """Hamilton product a * b of (..., 4) quaternions (apply b first, then a)."""
    xp = array_module(a, b)
    a, b = _float(a, xp), _float(b, xp)
    _check_last(a, (4,), "quaternion")
    _check_last(b, (4,), "quaternion")
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return xp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conj(q):
    """(..., 4) conjugate (the inverse of a unit quaternion)."""
    xp = array_module(q)
    q = _float(q, xp)
    _check_last(q, (4,), "quaternion")
    return q * xp.asarray([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_inv(q, eps: float = 1e-12):
    """(..., 4) inverse conj(q) / |q|^2 (exact for non-unit quaternions too)."""
    xp = array_module(q)
    q = _float(q, xp)
    return quat_conj(q) / xp.maximum(xp.sum(q * q, axis=-1, keepdims=True), eps)


def quat_normalize(q, eps: float = 1e-12):
    """(..., 4) unit quaternion; a zero quaternion stays zero instead of becoming NaN."""
    xp = array_module(q)
    q = _float(q, xp)
    _check_last(q, (4,), "quaternion")
    return q * _safe_rsqrt(xp.sum(q * q, axis=-1, keepdims=True), eps, xp)


def quat_standardize(q):
    """(..., 4) the representative with w >= 0 (q and -q are the same rotation)."""
    xp = array_module(q)
    q = _float(q, xp)
    return xp.where(q[..., :1] < 0, -q, q)


def quat_apply(q, v):
    """Rotates (..., 3) vectors by (..., 4) unit quaternions."""
    xp = array_module(q, v)
    q, v = _float(q, xp), _float(v, xp)
    _check_last(q, (4,), "quaternion")
    _check_last(v, (3,), "vector")
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * xp.cross(u, v)
    return v + w * t + xp.cross(u, t)


def quat_slerp(q0, q1, t, eps: float = 1e-6):
    """Shortest-path spherical interpolation.

    Args:
      q0, q1: (..., 4) unit quaternions.
      t: interpolation weight broadcastable against q0[..., 0] (0 -> q0, 1 -> q1).
      eps: below this angle gap (1 - |dot|) normalised linear interpolation is used.
    Returns:
      (..., 4) unit quaternions.
    """
    xp = array_module(q0, q1, t)
    q0, q1, t = _float(q0, xp), _float(q1, xp), _float(t, xp)
    t = t[..., None]
    dot = xp.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = xp.where(dot < 0, -q1, q1)  # shortest path: q and -q are the same rotation
    dot = xp.abs(dot)
    near = dot > 1.0 - eps
    # Substitute a harmless value on the near branch so neither branch produces NaN (or NaN grads).
    safe_dot = xp.where(near, 0.5, dot)
    theta = xp.arccos(xp.clip(safe_dot, -1.0, 1.0))
    sin_theta = xp.sin(theta)
    w0 = xp.where(near, 1.0 - t, xp.sin((1.0 - t) * theta) / sin_theta)
    w1 = xp.where(near, t, xp.sin(t * theta) / sin_theta)
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_to_matrix(q):
    """(..., 4) quaternions -> (..., 3, 3) rotation matrices (non-unit input is normalised)."""
    xp = array_module(q)
    q = _float(q, xp)
    _check_last(q, (4,), "quaternion")
    w, x, y, z = (q[..., i] for i in range(4))
    s = 2.0 / xp.maximum(xp.sum(q * q, axis=-1), 1e-30)
    rows = [
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
    ]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quat(m):
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions with w >= 0.

    Shepperd's method: of the four algebraically equivalent formulas, use the one whose pivot
    (4w^2, 4x^2, 4y^2 or 4z^2) is largest, so no division by a small number happens.
    """
    xp = array_module(m)
    m = _float(m, xp)
    _check_last(m, (3, 3), "rotation matrix")
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    t = xp.stack([1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22,
                  1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], axis=-1)
    cand = xp.stack([
        xp.stack([t[..., 0], m21 - m12, m02 - m20, m10 - m01], axis=-1),
        xp.stack([m21 - m12, t[..., 1], m01 + m10, m02 + m20], axis=-1),
        xp.stack([m02 - m20, m01 + m10, t[..., 2], m12 + m21], axis=-1),
        xp.stack([m10 - m01, m02 + m20, m12 + m21, t[..., 3]], axis=-1),
    ], axis=-2)  # (..., 4 candidates, 4)
    cand = cand * (0.5 / xp.sqrt(xp.maximum(t, 1e-12)))[..., None]
    best = xp.argmax(t, axis=-1)[..., None, None]
    q = xp.take_along_axis(cand, best, axis=-2)[..., 0, :]
    return quat_standardize(quat_normalize(q))


# ----------------------------------------------------------------------------- axis-angle
def axis_angle_to_quat(rotvec):
    """(..., 3) rotation vectors (axis * angle in radians) -> (..., 4) unit quaternions."""
    xp = array_module(rotvec)
    v = _float(rotvec, xp)
    _check_last(v, (3,), "rotation vector")
    sq = xp.sum(v * v, axis=-1, keepdims=True)
    small = sq < 1e-12
    angle = xp.sqrt(xp.where(small, 1.0, sq))
    # sin(angle/2)/angle, with its Taylor series near zero (finite gradients at the identity).
    k = xp.where(small, 0.5 - sq / 48.0, xp.sin(0.5 * angle) / angle)
    w = xp.where(small, 1.0 - sq / 8.0, xp.cos(0.5 * angle))
    return xp.concatenate([w, v * k], axis=-1)


def quat_to_axis_angle(q):
    """(..., 4) unit quaternions -> (..., 3) rotation vectors with angle in [0, pi]."""
    xp = array_module(q)
    q = quat_standardize(quat_normalize(q))
    w, u = q[..., :1], q[..., 1:]
    sq = xp.sum(u * u, axis=-1, keepdims=True)
    small = sq < 1e-12
    n = xp.sqrt(xp.where(small, 1.0, sq))
    k = xp.where(small, 2.0 / xp.maximum(w, 1e-12), 2.0 * xp.arctan2(n, w) / n)
    return u * k


def axis_angle_to_matrix(rotvec):
    """(..., 3) rotation vectors -> (..., 3, 3)."""
    return quat_to_matrix(axis_angle_to_quat(rotvec))


def matrix_to_axis_angle(m):
    """(..., 3, 3) -> (..., 3) rotation vectors."""
    return quat_to_axis_angle(matrix_to_quat(m))


# ----------------------------------------------------------------------------- 6-D
def matrix_to_rot6d(m):
    """(..., 3, 3) -> (..., 6) = [col0, col1] (first two columns)."""
    xp = array_module(m)
    m = _float(m, xp)
    _check_last(m, (3, 3), "rotation matrix")
    return xp.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def rot6d_to_matrix(d6, eps: float = 1e-8):
    """(..., 6) [col0, col1] -> (..., 3, 3) rotation matrices by Gram-Schmidt.

    Any 6-vector maps to a rotation; the normalisations are eps-guarded so that degenerate
    input (zero or parallel columns, as raw network output can be) stays finite, gradients too.
    """
    xp = array_module(d6)
    d6 = _float(d6, xp)
    _check_last(d6, (6,), "6-D rotation")
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 * _safe_rsqrt(xp.sum(a1 * a1, axis=-1, keepdims=True), eps, xp)
    a2 = a2 - xp.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = a2 * _safe_rsqrt(xp.sum(a2 * a2, axis=-1, keepdims=True), eps, xp)
    b3 = xp.cross(b1, b2)
    return xp.stack([b1, b2, b3], axis=-1)


def quat_to_rot6d(q):
    """(..., 4) -> (..., 6)."""
    return matrix_to_rot6d(quat_to_matrix(q))


def rot6d_to_quat(d6):
    """(..., 6) -> (..., 4) with w >= 0."""
    return matrix_to_quat(rot6d_to_matrix(d6))


# ----------------------------------------------------------------------------- Euler
def _parse_order(order) -> tuple[int, int, int]:
    if not isinstance(order, str) or order not in EULER_ORDERS:
        raise RotationError(f"unknown Euler order {order!r}; expected one of "
                            f"{', '.join(EULER_ORDERS)} (BVH channel order, intrinsic)")
    return tuple(_AXIS[c] for c in order)


def euler_to_quat(angles, order: str, degrees: bool = True):
    """BVH Euler angles -> unit quaternions.

    Args:
      angles: (..., 3) angles in channel order (angles[..., 0] belongs to order[0]).
      order: one of EULER_ORDERS; R = R_order[0] @ R_order[1] @ R_order[2].
      degrees: angles in degrees (BVH) rather than radians.
    Returns:
      (..., 4) unit quaternions (w, x, y, z).
    """
    axes = _parse_order(order)
    xp = array_module(angles)
    a = _float(angles, xp)
    _check_last(a, (3,), "Euler angles")
    if degrees:
        a = a * (math.pi / 180.0)
    q = None
    for i, axis in enumerate(axes):
        half = 0.5 * a[..., i]
        zero = xp.zeros_like(half)
        parts = [xp.cos(half), zero, zero, zero]
        parts[axis + 1] = xp.sin(half)
        qi = xp.stack(parts, axis=-1)
        q = qi if q is None else quat_mul(q, qi)
    return q


def euler_to_matrix(angles, order: str, degrees: bool = True):
    """(..., 3) BVH Euler angles -> (..., 3, 3)."""
    return quat_to_matrix(euler_to_quat(angles, order, degrees))


def matrix_to_euler(m, order: str, degrees: bool = True, eps: float = 1e-9):
    """(..., 3, 3) rotation matrices -> (..., 3) angles in channel order.

    The middle angle lies in [-90, 90] degrees and the others in [-180, 180] (scipy's ranges).
    At gimbal lock (middle angle +-90) the third angle is set to 0.
    """
    i, j, k = _parse_order(order)
    xp = array_module(m)
    m = _float(m, xp)
    _check_last(m, (3, 3), "rotation matrix")
    # Parity of (i, j, k): +1 for the cyclic orders XYZ, YZX, ZXY.
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    cos_b = xp.sqrt(m[..., i, i] ** 2 + m[..., i, j] ** 2)
    locked = cos_b < eps
    b = xp.arctan2(s * m[..., i, k], cos_b)
    a = xp.where(locked, xp.arctan2(s * m[..., k, j], m[..., j, j]),
                 xp.arctan2(-s * m[..., j, k], m[..., k, k]))
    c = xp.where(locked, xp.zeros_like(b), xp.arctan2(-s * m[..., i, j], m[..., i, i]))
    out = xp.stack([a, b, c], axis=-1)
    return out * (180.0 / math.pi) if degrees else out


def quat_to_euler(q, order: str, degrees: bool = True):
    """(..., 4) quaternions -> (..., 3) BVH Euler angles in channel order (see matrix_to_euler)."""
    _parse_order(order)
    return matrix_to_euler(quat_to_matrix(q), order, degrees)


# ----------------------------------------------------------------------------- metrics
def geodesic_angle(ra, rb, eps: float = 1e-6):
    """(..., 3, 3) x (..., 3, 3) -> (...,) angle of Ra^T Rb in radians.

    arccos(clamp((tr(Ra^T Rb) - 1) / 2, -1 + eps, 1 - eps)); the clamp keeps the gradient
    finite at zero and pi (paper, training objective).
    """
    xp = array_module(ra, rb)
    ra, rb = _float(ra, xp), _float(rb, xp)
    _check_last(ra, (3, 3), "rotation matrix")
    _check_last(rb, (3, 3), "rotation matrix")
    trace = xp.sum(ra * rb, axis=(-2, -1))  # tr(A^T B) = sum_ij A_ij B_ij
    return xp.arccos(xp.clip(0.5 * (trace - 1.0), -1.0 + eps, 1.0 - eps))


def yaw_quat(angle):
    """(...,) angles in radians -> (..., 4) rotations about +y (x toward -z for positive angles)."""
    xp = array_module(angle)
    a = _float(angle, xp)
    zero = xp.zeros_like(a)
    return xp.stack([xp.cos(0.5 * a), zero, xp.sin(0.5 * a), zero], axis=-1)
