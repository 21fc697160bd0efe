"""Resampling, canonicalisation, 12-D features (encode/decode) and dataset statistics."""
import json
import math
import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from unimate_jax import kinematics as kin
from unimate_jax import motion
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.names import FacingPair
from unimate_jax.skeleton import Skeleton

from conftest import CHICKEN_BVH

# The bundled clips (unimate_jax/assets/truebones_chicken): the tests run in any clone.
DATA = CHICKEN_BVH.parent


def pair(right, left, body_axis=False):
    return FacingPair(right=right, left=left, source="body_axis" if body_axis else "test",
                      body_axis=body_axis)


EMPTY = pair(None, None)


def random_skeleton(rng, j):
    parents = [-1] + [int(rng.integers(0, i)) for i in range(1, j)]
    offsets = rng.normal(size=(j, 3))
    return Skeleton.from_parents(parents, offsets, [f"j{i}" for i in range(j)])[0]


def smooth_motion(rng, skel, t, fps=30.0, local_noise=0.0):
    """Sinusoidal local rotations, a turning root with a wandering trajectory."""
    j = skel.num_joints
    time = np.arange(t)[:, None, None] / fps
    amp = rng.uniform(0.1, 0.8, size=(1, j, 3))
    freq = rng.uniform(0.3, 2.0, size=(1, j, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(1, j, 3))
    rotvec = amp * np.sin(2 * np.pi * freq * time + phase)
    rotvec[:, 0, 1] += rng.uniform(-3, 3) + 0.8 * time[:, 0, 0]  # root yaw: arbitrary facing, turning
    quats = rot.axis_angle_to_quat(rotvec)
    root = rng.normal(size=3) * 5 + np.cumsum(rng.normal(scale=0.05, size=(t, 3)), axis=0)
    local = None
    if local_noise:
        local = np.broadcast_to(skel.offsets, (t, j, 3)) + local_noise * rng.normal(size=(t, j, 3))
    return Animation(skel, quats, root, fps, local_translations=local, name="clip")


@pytest.fixture(scope="module")
def clip():
    rng = np.random.default_rng(0)
    skel = random_skeleton(rng, 11)
    return smooth_motion(rng, skel, 40), pair(3, 5)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ----------------------------------------------------------------------------- resample
def test_resample_same_rate_is_exact(clip):
    anim, _ = clip
    assert motion.resample(anim, 30.0) is anim


def test_resample_downsample_picks_frames(clip):
    anim, _ = clip
    fast = anim.replace(fps=60.0)
    out = motion.resample(fast, 30.0)
    assert out.num_frames == 20 and out.fps == 30.0
    np.testing.assert_allclose(np.abs(np.sum(out.rotations * anim.rotations[::2], -1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(out.root_positions, anim.root_positions[::2], atol=1e-12)


def test_resample_interpolates_slerp_and_lerp():
    rng = np.random.default_rng(1)
    skel = random_skeleton(rng, 4)
    anim = smooth_motion(rng, skel, 25, fps=24.0, local_noise=0.1)
    out = motion.resample(anim, 30.0)
    n = int(math.floor(24 * 30 / 24)) + 1
    assert out.num_frames == n
    times = np.arange(n) / 30.0
    src_times = np.arange(25) / 24.0
    for jnt in range(4):
        ref = Slerp(src_times, Rotation.from_quat(np.roll(anim.rotations[:, jnt], -1, -1)))(times)
        np.testing.assert_allclose(np.abs(np.sum(out.rotations[:, jnt] * np.roll(ref.as_quat(), 1, -1), -1)),
                                   1.0, atol=1e-10)
        for ax in range(3):
            np.testing.assert_allclose(out.local_translations[:, jnt, ax],
                                       np.interp(times, src_times, anim.local_translations[:, jnt, ax]),
                                       atol=1e-12)
    np.testing.assert_allclose(out.root_positions[:, 1], np.interp(times, src_times, anim.root_positions[:, 1]),
                               atol=1e-12)


# ----------------------------------------------------------------------------- canonicalize
def test_canonical_properties(clip):
    anim, facing = clip
    can = motion.canonicalize(anim, facing)
    out = can.animation
    pos = kin.world_positions(out)
    assert out.fps == 30.0 and out.local_translations is None
    np.testing.assert_allclose(pos[0, 0, [0, 2]], 0.0, atol=1e-12)
    scale = 1.0 / anim.skeleton.diameter()
    np.testing.assert_allclose(pos[0, 0, 1], anim.root_positions[0, 1] * scale, atol=1e-12)
    np.testing.assert_allclose(out.skeleton.diameter(), 1.0, atol=1e-12)
    np.testing.assert_allclose(unit(motion.pair_direction(pos[0], facing)), [0.0, 0.0, 1.0], atol=1e-6)
    # Canonical positions are the source positions under the recorded similarity transform.
    np.testing.assert_allclose(pos, can.transform.apply(kin.world_positions(anim)), atol=1e-12)
    # The rest pose is only scaled, and stands over the origin: every clip of a rig shares one
    # canonical skeleton.
    np.testing.assert_allclose(out.skeleton.offsets[1:], anim.skeleton.offsets[1:] * scale, atol=1e-12)
    np.testing.assert_allclose(out.skeleton.offsets[0], [0.0, anim.skeleton.offsets[0, 1] * scale, 0.0],
                               atol=1e-12)


def test_to_source_inverts(clip):
    anim, facing = clip
    can = motion.canonicalize(anim, facing)
    back = can.to_source()
    np.testing.assert_allclose(kin.world_positions(back), kin.world_positions(anim), atol=1e-10)
    np.testing.assert_allclose(back.skeleton.offsets[1:], anim.skeleton.offsets[1:], atol=1e-12)
    np.testing.assert_allclose(can.transform.invert(can.transform.apply(anim.root_positions)),
                               anim.root_positions, atol=1e-12)
    # Driving the original rig directly.
    back2 = can.to_source(skeleton=anim.skeleton)
    np.testing.assert_allclose(kin.world_positions(back2), kin.world_positions(anim), atol=1e-10)


def test_z_up_source_matches_y_up(clip):
    anim, facing = clip
    g = motion.up_rotation("z")  # z-up -> y-up; build the z-up twin of the clip with G^T
    gq = rot.matrix_to_quat(g.T)
    skel_z = anim.skeleton.with_offsets(anim.skeleton.offsets @ g)
    rots_z = rot.quat_mul(rot.quat_mul(gq, anim.rotations), rot.quat_conj(gq))
    anim_z = Animation(skel_z, rots_z, anim.root_positions @ g, anim.fps)
    # The twin is z-up: its z coordinates are the original's heights.
    np.testing.assert_allclose(kin.world_positions(anim_z)[..., 2], kin.world_positions(anim)[..., 1], atol=1e-12)
    a = motion.canonicalize(anim, facing)
    b = motion.canonicalize(anim_z, facing, up_axis="z")
    np.testing.assert_allclose(kin.world_positions(b.animation), kin.world_positions(a.animation), atol=1e-10)
    np.testing.assert_allclose(b.animation.skeleton.offsets, a.animation.skeleton.offsets, atol=1e-12)
    np.testing.assert_allclose(kin.world_positions(b.to_source()), kin.world_positions(anim_z), atol=1e-10)
    with pytest.raises(motion.MotionError, match="up axis"):
        motion.canonicalize(anim, facing, up_axis="x")


def test_body_axis_and_empty_pairs(clip):
    anim, _ = clip
    axis = pair(7, 2, body_axis=True)
    pos = kin.world_positions(motion.canonicalize(anim, axis).animation)
    d = pos[0, 7] - pos[0, 2]
    np.testing.assert_allclose(unit(d * [1, 0, 1]), [0.0, 0.0, 1.0], atol=1e-6)
    # No pair: no yaw, only translation and scale.
    can = motion.canonicalize(anim, EMPTY)
    assert can.transform.yaw == 0.0
    src = kin.world_positions(anim) / anim.skeleton.diameter()
    np.testing.assert_allclose(kin.world_positions(can.animation), src - src[0, 0] * [1, 0, 1], atol=1e-12)


def test_invalid_pair_raises(clip):
    anim, _ = clip
    with pytest.raises(motion.MotionError, match="facing pair"):
        motion.canonicalize(anim, pair(3, 99))
    with pytest.raises(motion.MotionError, match="both sides"):
        motion.canonicalize(anim, pair(4, 4))


def test_local_translations_become_mean_offsets():
    rng = np.random.default_rng(2)
    skel = random_skeleton(rng, 6)
    anim = smooth_motion(rng, skel, 30, local_noise=0.2)
    can = motion.canonicalize(anim, pair(1, 2))
    mean = anim.local_translations[:, 1:].mean(0)
    d = can.animation.skeleton.diameter()
    assert can.animation.local_translations is None
    np.testing.assert_allclose(d, 1.0, atol=1e-12)
    np.testing.assert_allclose(can.animation.skeleton.offsets[1:] * (1.0 / can.transform.scale), mean, atol=1e-12)


# ----------------------------------------------------------------------------- features
@pytest.mark.parametrize("seed", [3, 4, 5])
def test_encode_decode_round_trip(seed):
    rng = np.random.default_rng(seed)
    skel = random_skeleton(rng, int(rng.integers(2, 24)))
    anim = smooth_motion(rng, skel, 33, fps=float(rng.choice([24.0, 30.0, 60.0])),
                         local_noise=0.05 * (seed % 2))
    facing = pair(0, skel.num_joints - 1)
    can = motion.canonicalize(anim, facing)
    feats = motion.encode(anim, facing)
    assert feats.shape == (can.animation.num_frames, skel.num_joints, 12) and feats.dtype == np.float64
    np.testing.assert_allclose(feats, motion.encode(can.animation, facing, canonical=False), atol=1e-12)
    dec = motion.decode(feats, can.animation.skeleton)
    np.testing.assert_allclose(kin.world_positions(dec), kin.world_positions(can.animation), atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(dec.rotations * can.animation.rotations, -1)), 1.0, atol=1e-9)
    # The array-generic decoder gives the same positions.
    np.testing.assert_allclose(motion.features_to_positions(feats, skel.parents, can.animation.skeleton.offsets),
                               kin.world_positions(can.animation), atol=1e-9)


def test_features_invariant_to_source_similarity(clip):
    # Canonicalisation removes yaw, horizontal translation and scale of the source clip.
    anim, facing = clip
    k, yaw, shift = 3.7, 1.1, np.array([4.0, 0.0, -9.0])
    yq = rot.yaw_quat(np.asarray(yaw))
    rots = anim.rotations.copy()
    rots[:, 0] = rot.quat_mul(yq, rots[:, 0])
    moved = Animation(anim.skeleton.scaled(k), rots, rot.quat_apply(yq, anim.root_positions) * k + shift, anim.fps)
    np.testing.assert_allclose(motion.encode(moved, facing), motion.encode(anim, facing), atol=1e-10)


def test_feature_semantics_on_rigid_turning_body():
    # Root turns about y, all other joints at rest: non-root p is the rest layout in the facing
    # frame, constant over time; v are the finite differences; root r is the yaw.
    names = ["root", "rhip", "lhip", "spine", "head"]
    offsets = np.array([[0, 1, 0], [-0.3, 0, 0], [0.3, 0, 0], [0, 0.5, 0.1], [0, 0.4, 0.2]], float)
    skel, _ = Skeleton.from_parents([-1, 0, 0, 0, 3], offsets, names)
    t = 12
    yaw = np.linspace(0.2, 2.5, t)
    rots = np.tile([1.0, 0, 0, 0], (t, 5, 1))
    rots[:, 0] = rot.yaw_quat(yaw)
    root = np.stack([np.linspace(0, 1, t), np.full(t, 1.0), np.zeros(t)], -1)
    anim = Animation(skel, rots, root, 30.0)
    for facing in (pair(1, 2), EMPTY):  # empty pair: the root's heading, the same here
        f = motion.encode(anim, facing, canonical=False)
        rest = skel.rest_positions
        expected = rest[1:] - rest[0] * [1, 0, 1]
        np.testing.assert_allclose(f[:, 1:, 0:3], np.broadcast_to(expected, (t, 4, 3)), atol=1e-12)
        np.testing.assert_allclose(f[:, 0, 0:3], root, atol=1e-12)
        np.testing.assert_allclose(f[:, 0, 3:9], rot.quat_to_rot6d(rots[:, 0]), atol=1e-12)
        np.testing.assert_allclose(f[:, 1:, 3:9], np.broadcast_to(rot.matrix_to_rot6d(np.eye(3)), (t, 4, 6)))
        pos = kin.world_positions(anim)
        np.testing.assert_allclose(f[:-1, :, 9:], pos[1:] - pos[:-1], atol=1e-12)
        np.testing.assert_allclose(f[-1, :, 9:], f[-2, :, 9:])
    # Headings follow the yaw of the facing pair.
    wr, wp = kin.world_transforms(anim)
    np.testing.assert_allclose(motion.facing_headings(wr, wp, pair(1, 2)), yaw, atol=1e-12)


def test_single_frame_and_single_joint():
    skel, _ = Skeleton.from_parents([-1], np.zeros((1, 3)), ["root"])
    anim = Animation(skel, np.tile([1.0, 0, 0, 0], (1, 1, 1)), np.array([[1.0, 2.0, 3.0]]), 30.0)
    f = motion.encode(anim, EMPTY)
    assert f.shape == (1, 1, 12)
    np.testing.assert_allclose(f[0, 0, :3], [0.0, 2.0, 0.0])
    np.testing.assert_allclose(f[0, 0, 9:], 0.0)


def test_decode_errors(clip):
    anim, facing = clip
    feats = motion.encode(anim, facing)
    with pytest.raises(motion.MotionError, match="expected"):
        motion.decode(feats[:, :5], anim.skeleton)
    bad = feats.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(motion.MotionError, match="NaN"):
        motion.decode(bad, anim.skeleton)


def test_features_to_positions_jnp(clip):
    import jax
    import jax.numpy as jnp

    anim, facing = clip
    can = motion.canonicalize(anim, facing)
    feats = motion.encode(can.animation, facing, canonical=False)
    skel = can.animation.skeleton
    f = jax.jit(lambda x: motion.features_to_positions(x, skel.parents, skel.offsets))
    out = f(jnp.asarray(feats[None], jnp.float32))  # a batch dimension
    assert out.shape == (1,) + feats.shape[:2] + (3,)
    np.testing.assert_allclose(np.asarray(out[0]), kin.world_positions(can.animation), atol=1e-4)


def test_chicken_round_trip():
    from unimate_jax import io

    for fname in ("Chicken_Walk.bvh", "Chicken_IdlePecking.bvh"):
        anim = io.load_bvh(DATA / fname)
        can = motion.canonicalize(anim)  # facing from the joint names
        pos = kin.world_positions(can.animation)
        np.testing.assert_allclose(pos[0, 0, [0, 2]], 0.0, atol=1e-9)
        np.testing.assert_allclose(can.animation.skeleton.diameter(), 1.0, atol=1e-9)
        if can.facing is not None and can.facing.right is not None:
            np.testing.assert_allclose(unit(motion.pair_direction(pos[0], can.facing)), [0, 0, 1], atol=1e-6)
        feats = motion.encode(anim)
        assert np.all(np.isfinite(feats))
        dec = motion.decode(feats, can.animation.skeleton)
        np.testing.assert_allclose(kin.world_positions(dec), pos, atol=1e-5)


# ----------------------------------------------------------------------------- statistics
@pytest.fixture(scope="module")
def feature_set():
    rng = np.random.default_rng(9)
    return [rng.normal(loc=i, scale=1 + i, size=(int(rng.integers(1, 20)), int(rng.integers(1, 8)), 12))
            for i in range(6)]


def test_stats_match_concatenation(feature_set):
    stats = motion.FeatureStats.compute(iter(feature_set), eps=1e-8)  # a one-pass iterator
    roots = np.concatenate([f[:, 0] for f in feature_set])
    rest = np.concatenate([f[:, 1:].reshape(-1, 12) for f in feature_set])
    np.testing.assert_allclose(stats.root_mean, roots.mean(0), atol=1e-12)
    np.testing.assert_allclose(stats.root_std, roots.std(0), atol=1e-12)
    np.testing.assert_allclose(stats.joint_mean, rest.mean(0), atol=1e-12)
    np.testing.assert_allclose(stats.joint_std, rest.std(0), atol=1e-12)


def test_stats_floor_and_errors():
    const = np.ones((5, 3, 12))
    stats = motion.FeatureStats.compute([const], eps=1e-3)
    np.testing.assert_allclose(stats.root_std, 1e-3)
    assert np.all(np.isfinite(stats.normalize(const)))
    with pytest.raises(motion.MotionError, match="no frames"):
        motion.FeatureStats.compute([])
    with pytest.raises(motion.MotionError, match="clip 1"):
        motion.FeatureStats.compute([const, np.ones((5, 3, 11))])


def test_normalize_round_trip_and_mask(feature_set):
    stats = motion.FeatureStats.compute(feature_set)
    x = feature_set[3]
    y = stats.normalize(x)
    np.testing.assert_allclose(y[:, 0], (x[:, 0] - stats.root_mean) / stats.root_std, atol=1e-12)
    np.testing.assert_allclose(y[:, 1:], (x[:, 1:] - stats.joint_mean) / stats.joint_std, atol=1e-12)
    np.testing.assert_allclose(stats.denormalize(y), x, atol=1e-12)
    batch = np.stack([x, x])
    mask = np.ones(batch.shape[:-1], bool)
    mask[1, :, -1] = False
    yb = stats.normalize(batch, joint_mask=mask)
    assert np.all(yb[1, :, -1] == 0) and np.allclose(yb[0], y)


def test_normalize_jnp(feature_set):
    import jax
    import jax.numpy as jnp

    stats = motion.FeatureStats.compute(feature_set)
    x = feature_set[2].astype(np.float32)
    y = jax.jit(stats.normalize)(jnp.asarray(x))
    assert y.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(y), stats.normalize(x), atol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.denormalize(y)), x, atol=1e-4)


def test_stats_json_round_trip(tmp_path, feature_set):
    stats = motion.FeatureStats.compute(feature_set)
    path = tmp_path / "stats.json"
    stats.save(path)
    stats.save(path)  # overwrite in place
    assert os.listdir(tmp_path) == ["stats.json"]  # no temp files left behind
    loaded = motion.FeatureStats.load(path)
    for field in ("root_mean", "root_std", "joint_mean", "joint_std"):
        np.testing.assert_array_equal(getattr(loaded, field), getattr(stats, field))
    assert motion.FeatureStats.from_dict(json.loads(path.read_text())).eps == stats.eps
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(motion.MotionError, match="bad.json: invalid JSON at line 1"):
        motion.FeatureStats.load(tmp_path / "bad.json")
    d = stats.to_dict()
    del d["joint_std"]
    with pytest.raises(motion.MotionError, match="joint_std"):
        motion.FeatureStats.from_dict(d)
    d = stats.to_dict()
    d["root_mean"] = d["root_mean"][:5]
    with pytest.raises(motion.MotionError, match="root_mean"):
        motion.FeatureStats.from_dict(d)
    with pytest.raises(motion.MotionError, match="not found"):
        motion.FeatureStats.load(tmp_path / "missing.json")


def test_root_trajectory_modes_agree_on_encoded_clips_and_differ_on_jitter(random_animation):
    from unimate_jax import motion

    anim = random_animation(4, num_joints=6, num_frames=12)
    feats = motion.encode(anim)
    ref = motion.root_trajectory(feats, "position")
    for mode in ("velocity", "hybrid", "fused"):
        np.testing.assert_allclose(motion.root_trajectory(feats, mode), ref, atol=1e-9)
    noisy = feats.copy()
    noisy[1:, 0, 0:3] += 0.5 * np.random.default_rng(0).standard_normal((11, 3))  # jittery positions
    smooth = motion.root_trajectory(noisy, "velocity")
    np.testing.assert_allclose(smooth, ref, atol=1e-9)  # velocities untouched -> clean path
    hybrid = motion.root_trajectory(noisy, "hybrid")
    np.testing.assert_allclose(hybrid[:, [0, 2]], ref[:, [0, 2]], atol=1e-9)
    np.testing.assert_allclose(hybrid[:, 1], noisy[:, 0, 1])
    # fused: the least-squares path (checked against the dense normal equations), which keeps
    # the clean shape of the velocities while its mean follows the positions
    fused = motion.root_trajectory(noisy, "fused")
    w, t = motion.ROOT_FUSION_WEIGHT, 12
    d = np.diff(np.eye(t), axis=0)
    dense = np.linalg.solve(np.eye(t) + w * d.T @ d, noisy[:, 0, 0:3] + w * d.T @ noisy[:-1, 0, 9:12])
    np.testing.assert_allclose(fused, dense, atol=1e-9)
    np.testing.assert_allclose(np.diff(fused, axis=0), np.diff(ref, axis=0), atol=0.05)
    np.testing.assert_allclose(fused.mean(0), noisy[:, 0, 0:3].mean(0), atol=1e-9)
    with pytest.raises(motion.MotionError, match="unknown root trajectory"):
        motion.root_trajectory(feats, "spline")
