"""Rotation conversions against scipy's independent implementation, numpy and jnp paths."""
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from unimate_jax import rotations as rot

RNG = np.random.default_rng(0)


def wxyz(r: Rotation) -> np.ndarray:
    return np.roll(r.as_quat(), 1, axis=-1)


def as_scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.roll(q, -1, axis=-1))


def same_rotation(qa, qb, atol=1e-9):
    # q and -q are the same rotation.
    dot = np.abs(np.sum(qa * qb, axis=-1))
    np.testing.assert_allclose(dot, 1.0, atol=atol)


@pytest.fixture(scope="module")
def rand_rot():
    return Rotation.random(64, random_state=1)


def test_quat_matrix_match_scipy(rand_rot):
    q = wxyz(rand_rot)
    np.testing.assert_allclose(rot.quat_to_matrix(q), rand_rot.as_matrix(), atol=1e-12)
    back = rot.matrix_to_quat(rand_rot.as_matrix())
    same_rotation(back, q)
    assert np.all(back[..., 0] >= 0)


@pytest.mark.parametrize("axis", range(3))
def test_matrix_to_quat_every_shepperd_branch(axis):
    # Angles near pi make x, y or z the largest component: the other branches are ill-conditioned.
    for angle in (np.pi, np.pi - 1e-7, 3.0, 1e-9, 0.0):
        v = np.zeros(3)
        v[axis] = angle
        r = Rotation.from_rotvec(v)
        q = rot.matrix_to_quat(r.as_matrix())
        same_rotation(q, wxyz(r), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-14)


def test_quat_mul_inv_apply(rand_rot):
    a, b = rand_rot[:32], rand_rot[32:]
    prod = rot.quat_mul(wxyz(a), wxyz(b))
    same_rotation(prod, wxyz(a * b))
    ident = rot.quat_mul(wxyz(a), rot.quat_inv(wxyz(a)))
    same_rotation(ident, np.array([1.0, 0, 0, 0]))
    # quat_inv of a non-unit quaternion is the true inverse.
    q = 3.0 * wxyz(a)
    np.testing.assert_allclose(rot.quat_mul(q, rot.quat_inv(q)), np.tile([1.0, 0, 0, 0], (32, 1)),
                               atol=1e-12)
    v = RNG.normal(size=(32, 3))
    np.testing.assert_allclose(rot.quat_apply(wxyz(a), v), a.apply(v), atol=1e-12)
    # Broadcasting: one rotation, many vectors.
    np.testing.assert_allclose(rot.quat_apply(wxyz(a[0]), v), a[0].apply(v), atol=1e-12)


def test_slerp_endpoints_midpoint_shortest_path(rand_rot):
    q0, q1 = wxyz(rand_rot[:16]), wxyz(rand_rot[16:32])
    same_rotation(rot.quat_slerp(q0, q1, 0.0), q0, atol=1e-12)
    same_rotation(rot.quat_slerp(q0, q1, 1.0), q1, atol=1e-12)
    mid = rot.quat_slerp(q0, q1, 0.5)
    rel = (as_scipy(q0).inv() * as_scipy(mid)).magnitude()
    full = (as_scipy(q0).inv() * as_scipy(q1)).magnitude()
    np.testing.assert_allclose(rel, full / 2, atol=1e-10)
    # -q1 is the same rotation: the result must not take the long way round.
    same_rotation(rot.quat_slerp(q0, -q1, 0.5), mid, atol=1e-12)
    for i in range(3):
        ref = Slerp([0, 1], as_scipy(np.stack([q0[i], q1[i]])))([0.3])
        same_rotation(rot.quat_slerp(q0[i], q1[i], 0.3), wxyz(ref)[0], atol=1e-10)
    # Per-element weights broadcast against the leading shape.
    t = np.linspace(0, 1, 16)
    out = rot.quat_slerp(q0, q1, t)
    same_rotation(out[0], q0[0], atol=1e-12)
    same_rotation(out[-1], q1[-1], atol=1e-12)


def test_slerp_near_identical_is_finite():
    q0 = wxyz(Rotation.from_rotvec([0.3, 0.2, 0.1]))
    q1 = wxyz(Rotation.from_rotvec([0.3, 0.2, 0.1 + 1e-9]))
    out = rot.quat_slerp(q0, q1, 0.5)
    assert np.all(np.isfinite(out))
    same_rotation(out, q0, atol=1e-12)
    same_rotation(rot.quat_slerp(q0, q0, 0.7), q0, atol=1e-14)


def test_axis_angle_round_trip(rand_rot):
    v = rand_rot.as_rotvec()
    same_rotation(rot.axis_angle_to_quat(v), wxyz(rand_rot), atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_axis_angle(wxyz(rand_rot)), v, atol=1e-10)
    np.testing.assert_allclose(rot.axis_angle_to_matrix(v), rand_rot.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_axis_angle(rand_rot.as_matrix()), v, atol=1e-9)
    small = np.array([[0, 0, 0], [1e-9, 0, 0], [0, -3e-7, 1e-8]])
    np.testing.assert_allclose(rot.quat_to_axis_angle(rot.axis_angle_to_quat(small)), small, atol=1e-15)


def test_rot6d_layout_and_round_trip(rand_rot):
    m = rand_rot.as_matrix()
    d6 = rot.matrix_to_rot6d(m)
    assert d6.shape == (64, 6)
    np.testing.assert_array_equal(d6[:, :3], m[:, :, 0])
    np.testing.assert_array_equal(d6[:, 3:], m[:, :, 1])
    np.testing.assert_allclose(rot.rot6d_to_matrix(d6), m, atol=1e-12)
    same_rotation(rot.rot6d_to_quat(rot.quat_to_rot6d(wxyz(rand_rot))), wxyz(rand_rot), atol=1e-12)


def test_rot6d_orthonormalises_arbitrary_input():
    x = RNG.normal(size=(50, 6))
    m = rot.rot6d_to_matrix(x)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)
    # First column is the normalised first input column; second lies in the plane of both.
    np.testing.assert_allclose(m[:, :, 0], x[:, :3] / np.linalg.norm(x[:, :3], axis=1, keepdims=True),
                               atol=1e-12)
    assert np.all(np.isfinite(rot.rot6d_to_matrix(np.zeros(6))))


@pytest.mark.parametrize("order", rot.EULER_ORDERS)
def test_euler_matches_scipy_intrinsic(order, rand_rot):
    angles = RNG.uniform(-180, 180, size=(40, 3))
    angles[:, 1] = RNG.uniform(-89, 89, size=40)  # away from gimbal lock: unique angles
    ref = Rotation.from_euler(order, angles, degrees=True)
    q = rot.euler_to_quat(angles, order)
    same_rotation(q, wxyz(ref), atol=1e-12)
    np.testing.assert_allclose(rot.euler_to_matrix(angles, order), ref.as_matrix(), atol=1e-12)
    # Explicit composition R = R_first @ R_second @ R_third.
    parts = [Rotation.from_euler(ax, angles[:, i:i + 1], degrees=True).as_matrix() for i, ax in enumerate(order)]
    np.testing.assert_allclose(rot.euler_to_matrix(angles, order), parts[0] @ parts[1] @ parts[2], atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_euler(q, order), angles, atol=1e-8)
    # Arbitrary rotations: same angles as scipy's decomposition, radians too.
    np.testing.assert_allclose(rot.quat_to_euler(wxyz(rand_rot), order, degrees=False),
                               rand_rot.as_euler(order), atol=1e-8)


@pytest.mark.parametrize("order", rot.EULER_ORDERS)
def test_euler_gimbal_lock_reconstructs(order):
    angles = np.array([[30.0, 90.0, 20.0], [-70.0, -90.0, 45.0], [10.0, 90.0 - 1e-12, 0.0]])
    m = rot.euler_to_matrix(angles, order)
    back = rot.matrix_to_euler(m, order)
    assert np.all(np.isfinite(back))
    np.testing.assert_allclose(rot.euler_to_matrix(back, order), m, atol=1e-9)


@pytest.mark.parametrize("bad", ["xyz", "XYX", "XY", "", None, 3])
def test_unknown_euler_order(bad):
    with pytest.raises(rot.RotationError, match="Euler order"):
        rot.euler_to_quat(np.zeros(3), bad)
    with pytest.raises(rot.RotationError):
        rot.quat_to_euler(np.array([1.0, 0, 0, 0]), bad)


def test_bad_shape_raises():
    with pytest.raises(rot.RotationError, match="trailing shape"):
        rot.quat_to_matrix(np.zeros((5, 3)))
    with pytest.raises(rot.RotationError):
        rot.rot6d_to_matrix(np.zeros(5))


def test_geodesic_angle(rand_rot):
    a, b = rand_rot[:32], rand_rot[32:]
    ang = rot.geodesic_angle(a.as_matrix(), b.as_matrix())
    np.testing.assert_allclose(ang, (a.inv() * b).magnitude(), atol=1e-6)
    # Clamped at both ends (finite, within eps of 0 and pi).
    zero = rot.geodesic_angle(np.eye(3), np.eye(3))
    assert 0 < zero < 2e-3
    flip = rot.geodesic_angle(np.eye(3), np.diag([1.0, -1.0, -1.0]))
    assert np.pi - 2e-3 < flip < np.pi


def test_dtype_preserved_and_int_promoted():
    q = wxyz(Rotation.random(4, random_state=3)).astype(np.float32)
    assert rot.quat_to_matrix(q).dtype == np.float32
    assert rot.matrix_to_rot6d(rot.quat_to_matrix(q)).dtype == np.float32
    assert rot.euler_to_quat(np.zeros((2, 3), np.float32), "ZXY").dtype == np.float32
    assert rot.euler_to_quat(np.zeros((2, 3), np.int64), "ZXY").dtype == np.float64


def test_no_jax_import():
    code = ("import sys, unimate_jax.rotations, unimate_jax.kinematics, unimate_jax.motion; "
            "sys.exit(1 if 'jax' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# ----------------------------------------------------------------------------- jnp path
def test_jnp_matches_numpy(rand_rot):
    import jax
    import jax.numpy as jnp

    q = wxyz(rand_rot).astype(np.float32)
    m = rot.quat_to_matrix(q)
    e = np.array([[10.0, 20.0, 30.0]], np.float32)

    def ops(q, m, e):
        return {
            "matrix": rot.quat_to_matrix(q),
            "rot6d": rot.quat_to_rot6d(q),
            "axis_angle": rot.quat_to_axis_angle(q),
            "conj": rot.quat_conj(q),
            "from_matrix": rot.matrix_to_quat(m),
            "gram_schmidt": rot.rot6d_to_matrix(rot.matrix_to_rot6d(m)),
            "slerp": rot.quat_slerp(q[:8], q[8:16], 0.25),
            "euler": rot.euler_to_quat(e, "YXZ"),
            "to_euler": rot.quat_to_euler(q, "ZXY"),
            "geodesic": rot.geodesic_angle(m[:8], m[8:16]),
        }

    # One jit: the jnp path must trace (no numpy calls on tracers) and agree with numpy.
    out_j = jax.jit(ops)(jnp.asarray(q), jnp.asarray(m), jnp.asarray(e))
    out_n = ops(q, m, e)
    for key, ref in out_n.items():
        assert isinstance(out_j[key], jax.Array)
        got = np.asarray(out_j[key])
        if key == "from_matrix":
            same_rotation(got, ref, atol=1e-5)
        else:
            np.testing.assert_allclose(got, ref, atol=2e-4 if key in ("to_euler", "geodesic") else 2e-5,
                                       err_msg=key)
    # Mixed numpy/jax arguments go to jnp.
    assert isinstance(rot.quat_mul(q[:2], jnp.asarray(q[:2])), jax.Array)


def test_grad_through_rot6d_and_geodesic_is_finite():
    import jax
    import jax.numpy as jnp

    target = jnp.asarray(Rotation.random(3, random_state=5).as_matrix(), jnp.float32)

    def loss(d6, tgt):
        return jnp.sum(rot.geodesic_angle(rot.rot6d_to_matrix(d6), tgt))

    grad = jax.jit(jax.grad(loss))
    x = jnp.asarray(RNG.normal(size=(3, 6)), jnp.float32)
    assert np.all(np.isfinite(np.asarray(grad(x, target))))
    # At the target itself (arccos clamp) and at a degenerate all-zero input.
    at_target = rot.matrix_to_rot6d(target)
    assert np.all(np.isfinite(np.asarray(grad(at_target, target))))
    assert np.all(np.isfinite(np.asarray(grad(jnp.zeros((3, 6)), target))))
    # A gradient step reduces the angle (the gradient is meaningful, not just finite).
    g = grad(x, target)
    assert float(loss(x - 0.05 * g, target)) < float(loss(x, target))
    # Slerp and axis-angle at the identity.
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda v: jnp.sum(rot.axis_angle_to_quat(v)))(jnp.zeros(3)))))
    q = jnp.asarray([1.0, 0.0, 0.0, 0.0])
    gs = jax.grad(lambda t: jnp.sum(rot.quat_slerp(q, q, t)))(0.5)
    assert np.isfinite(float(gs))
