"""Forward kinematics against an independent scipy composition along each chain."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from unimate_jax import kinematics as kin
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.skeleton import Skeleton


def random_tree(rng, j):
    """Random tree in a random (non-BFS) labelling, then BFS-ordered by Skeleton.from_parents."""
    perm = rng.permutation(j)
    parents_topo = np.array([-1] + [int(rng.integers(0, i)) for i in range(1, j)])
    parents = np.empty(j, np.int64)
    for i in range(j):  # relabel node i as perm[i]
        parents[perm[i]] = -1 if parents_topo[i] < 0 else perm[parents_topo[i]]
    offsets = rng.normal(size=(j, 3))
    skel, _ = Skeleton.from_parents(parents, offsets, [f"j{i}" for i in range(j)])
    return skel


def scipy_fk(parents, quats, trans):
    """World positions by walking each joint's ancestor chain with scipy Rotation objects."""
    t, j = quats.shape[:2]
    out = np.zeros((t, j, 3))
    for f in range(t):
        for k in range(j):
            chain = [k]
            while chain[-1] != 0:
                chain.append(int(parents[chain[-1]]))
            chain = chain[::-1]  # root .. k
            acc_r = Rotation.identity()
            pos = np.zeros(3)
            for c in chain:
                pos = pos + acc_r.apply(trans[f, c])
                acc_r = acc_r * Rotation.from_quat(np.roll(quats[f, c], -1))
            out[f, k] = pos
    return out


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(7)
    skel = random_tree(rng, 13)
    t = 4
    quats = np.roll(Rotation.random(t * 13, random_state=2).as_quat(), 1, -1).reshape(t, 13, 4)
    trans = np.broadcast_to(skel.offsets, (t, 13, 3)).copy()
    trans[:, 0] = rng.normal(size=(t, 3))
    return skel, quats, trans


def test_fk_matches_scipy_chains(case):
    skel, quats, trans = case
    world_rot, world_pos = kin.forward_kinematics(skel.parents, quats, trans)
    np.testing.assert_allclose(world_pos, scipy_fk(skel.parents, quats, trans), atol=1e-12)
    # World rotation of each joint = product of local rotations from the root down.
    for k in (0, 5, 12):
        chain, c = [], k
        while True:
            chain.append(c)
            if c == 0:
                break
            c = int(skel.parents[c])
        ref = np.eye(3)
        for c in chain[::-1]:
            ref = ref @ rot.quat_to_matrix(quats[:, c])
        np.testing.assert_allclose(world_rot[:, k], ref, atol=1e-12)


def test_matrix_and_quaternion_inputs_agree(case):
    skel, quats, trans = case
    a = kin.forward_kinematics(skel.parents, quats, trans)
    b = kin.forward_kinematics(skel.parents, rot.quat_to_matrix(quats), trans)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-12)


def test_broadcast_and_rest_pose(case):
    skel, quats, trans = case
    ident = np.tile([1.0, 0, 0, 0], (skel.num_joints, 1))
    _, pos = kin.forward_kinematics(skel.parents, ident, skel.offsets)
    np.testing.assert_allclose(pos, skel.rest_positions, atol=1e-12)
    # Shared translations (J, 3) broadcast against per-frame rotations (T, J, 4).
    _, p1 = kin.forward_kinematics(skel.parents, quats, skel.offsets)
    _, p2 = kin.forward_kinematics(skel.parents, quats, np.broadcast_to(skel.offsets, quats.shape[:2] + (3,)))
    np.testing.assert_allclose(p1, p2)


def test_non_bfs_topological_order(case):
    # DFS order (parents[j] < j but depths interleave): levels are index arrays, same answer.
    parents = np.array([0, 0, 1, 2, 0, 4, 1])
    rng = np.random.default_rng(3)
    quats = np.roll(Rotation.random(2 * 7, random_state=4).as_quat(), 1, -1).reshape(2, 7, 4)
    trans = rng.normal(size=(2, 7, 3))
    _, pos = kin.forward_kinematics(parents, quats, trans)
    np.testing.assert_allclose(pos, scipy_fk(parents, quats, trans), atol=1e-12)


def test_world_positions_use_translation_channels(case):
    skel, quats, trans = case
    rng = np.random.default_rng(11)
    local = trans + 0.1 * rng.normal(size=trans.shape)
    anim = Animation(skel, quats, trans[:, 0], 30.0, local_translations=local)
    expected = local.copy()
    expected[:, 0] = trans[:, 0]  # row 0 of local_translations is ignored
    np.testing.assert_allclose(kin.world_positions(anim), scipy_fk(skel.parents, quats, expected), atol=1e-12)


def test_local_from_world_inverts_fk(case):
    skel, quats, trans = case
    world_rot, _ = kin.forward_kinematics(skel.parents, quats, trans)
    np.testing.assert_allclose(kin.local_from_world(skel.parents, world_rot), rot.quat_to_matrix(quats),
                               atol=1e-12)
    world_q = rot.matrix_to_quat(world_rot)
    local_q = kin.local_from_world(skel.parents, world_q)
    np.testing.assert_allclose(np.abs(np.sum(local_q * quats, -1)), 1.0, atol=1e-12)


def test_shape_errors(case):
    skel, quats, trans = case
    with pytest.raises(kin.KinematicsError, match="joints"):
        kin.forward_kinematics(skel.parents, quats[:, :5], trans)
    with pytest.raises(kin.KinematicsError, match="rotations"):
        kin.forward_kinematics(skel.parents, quats[..., :3], trans)
    with pytest.raises(kin.KinematicsError, match="parents"):
        kin.forward_kinematics(np.array([0, 2, 1]), quats[:, :3], trans[:, :3])


def test_single_joint():
    q = np.array([[[0.0, 1.0, 0.0, 0.0]]])
    r, p = kin.forward_kinematics(np.array([0]), q, np.array([[[1.0, 2.0, 3.0]]]))
    np.testing.assert_allclose(p, [[[1.0, 2.0, 3.0]]])
    np.testing.assert_allclose(r[0, 0], np.diag([1.0, -1.0, -1.0]), atol=1e-15)


def test_jnp_path_jit_grad(case):
    import jax
    import jax.numpy as jnp

    skel, quats, trans = case
    ref_rot, ref_pos = kin.forward_kinematics(skel.parents, quats, trans)
    fk = jax.jit(lambda q, t: kin.forward_kinematics(skel.parents, q, t))
    wr, wp = fk(jnp.asarray(quats, jnp.float32), jnp.asarray(trans, jnp.float32))
    np.testing.assert_allclose(np.asarray(wp), ref_pos, atol=1e-4)
    np.testing.assert_allclose(np.asarray(wr), ref_rot, atol=1e-5)

    # Gradient w.r.t. 6-D rotations and offsets: finite and equal to a numpy finite difference.
    d6 = rot.quat_to_rot6d(quats)

    def loss(d6, t):
        _, pos = kin.forward_kinematics(skel.parents, rot.rot6d_to_matrix(d6), t)
        return jnp.sum(jnp.sin(pos))

    g6, gt = jax.jit(jax.grad(loss, argnums=(0, 1)))(jnp.asarray(d6, jnp.float32), jnp.asarray(trans, jnp.float32))
    assert np.all(np.isfinite(np.asarray(g6))) and np.all(np.isfinite(np.asarray(gt)))

    def loss_np(t):
        _, pos = kin.forward_kinematics(skel.parents, quats, t)
        return np.sum(np.sin(pos))

    h = 1e-6
    e = np.zeros_like(trans)
    e[1, 7, 2] = h
    fd = (loss_np(trans + e) - loss_np(trans - e)) / (2 * h)
    np.testing.assert_allclose(float(gt[1, 7, 2]), fd, rtol=1e-3, atol=1e-4)


def test_jnp_deep_chain_matches_numpy():
    # A chain of 20 plus a side branch: many pointer-doubling steps and uneven depths.
    import jax.numpy as jnp

    parents = np.array([0] + list(range(20)) + [3, 21])
    j = parents.size
    rng = np.random.default_rng(5)
    quats = rot.axis_angle_to_quat(0.4 * rng.normal(size=(2, j, 3)))
    trans = rng.normal(size=(2, j, 3))
    ref_rot, ref_pos = kin.forward_kinematics(parents, quats, trans)
    np.testing.assert_allclose(ref_pos, scipy_fk(parents, quats, trans), atol=1e-12)
    wr, wp = kin.forward_kinematics(parents, jnp.asarray(quats, jnp.float32), jnp.asarray(trans, jnp.float32))
    np.testing.assert_allclose(np.asarray(wp), ref_pos, atol=1e-4)
    np.testing.assert_allclose(np.asarray(wr), ref_rot, atol=1e-5)


def test_linear_blend_skinning_matches_asset_deform(random_animation):
    """numpy and jitted jnp LBS equal `RiggedAsset.deform` (4 influences, translation channels)."""
    import jax
    import jax.numpy as jnp

    from unimate_jax.io.asset import RiggedAsset

    anim = random_animation(3, num_joints=9, num_frames=6, translations=True)
    skel = anim.skeleton
    rng = np.random.default_rng(0)
    v = 40
    verts = skel.rest_positions[rng.integers(0, 9, v)] + 0.3 * rng.normal(size=(v, 3))
    joints = rng.integers(0, 9, (v, 4))
    weights = rng.random((v, 4))
    weights[:5, 2:] = 0.0  # some vertices with fewer influences
    weights /= weights.sum(1, keepdims=True)
    asset = RiggedAsset(skel, verts, np.zeros((0, 3), np.int64), joints, weights)
    want = asset.deform(anim)
    world_rot, world_pos = kin.world_transforms(anim)
    got = kin.linear_blend_skinning(verts, joints, weights, world_rot, world_pos, skel.rest_positions)
    assert isinstance(got, np.ndarray) and got.shape == (6, v, 3)
    np.testing.assert_allclose(got, want, atol=1e-10)
    lbs = jax.jit(kin.linear_blend_skinning)
    got_j = lbs(*(jnp.asarray(a) for a in (verts, joints, weights, world_rot, world_pos,
                                          skel.rest_positions)))
    np.testing.assert_allclose(np.asarray(got_j), want, atol=1e-5)  # float32, |x| ~ 10
    with pytest.raises(kin.KinematicsError):
        kin.linear_blend_skinning(verts, joints[:, :3], weights, world_rot, world_pos,
                                  skel.rest_positions)
