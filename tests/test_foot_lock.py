"""Foot locking: planted feet stop sliding, bones keep their lengths, frames away from contact stay put."""
from pathlib import Path

import numpy as np
import pytest

from unimate_jax import io, kinematics
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.data import zoo
from unimate_jax.errors import UnimateError
from unimate_jax.metrics import foot_contact_metrics, ground_height, rest_root_height
from unimate_jax.names import standardize
from unimate_jax.contact import (CONTACT_OFF, detect_contacts, find_feet, heights_and_displacements,
                                 not_feet)
from unimate_jax.post import FootLockError, contact_joints, foot_lock, lock_and_measure, motion_floor
from unimate_jax.post.foot_lock import clip_length_unit, contact_segments
from unimate_jax.skeleton import Skeleton

T = 100
HOP_1, HOP_2 = range(0, 10), range(50, 65)  # root lifted 0.3 L: both feet in the air


def _sliding_biped():
    """A zoo biped standing with bent knees, feet dragged by the root between two hops.

    Frames 0-9 and 50-64 are hops (feet 0.3 L up). Frames 16-49 creep 0.008 L per frame (below
    the skate threshold: the foot is detected as planted but slides); frames 66-95 jitter, one
    0.04 L pop out and back every 5 frames (skating frames that the median filter absorbs).
    """
    rig = zoo.make_rig("biped", np.random.default_rng(3))
    skel = rig.skeleton
    stand = zoo.make_clip(rig, "stand_still", np.random.default_rng(4), frames=T).animation
    q = stand.rotations.copy()
    bend = np.radians(25)  # a crouch, so the anchors stay within the legs' reach
    for leg in rig.group("legs"):
        for joint, angle in zip(leg.joints[:3], (bend, -2 * bend, bend)):
            q[:, joint] = rot.quat_mul(rot.axis_angle_to_quat(leg.swing_axis * angle)[None], q[:, joint])
    rest = skel.rest_positions
    ground, length = ground_height(rest), rest_root_height(rest)
    crouched = stand.replace(rotations=q)
    root = crouched.root_positions.copy()
    root[:, 1] -= kinematics.world_positions(crouched)[..., 1].min(axis=1) - ground  # feet on the floor
    lift = np.zeros(T)
    lift[HOP_1] = 0.3
    lift[10:15] = [0.24, 0.18, 0.12, 0.06, 0.0]
    lift[HOP_2] = 0.3
    step = np.zeros(T)
    step[16:50] = 0.008
    for s in range(66, 96, 5):
        step[s:s + 2] = [0.04, -0.04]
    root[:, 1] += lift * length
    root[:, 0] += np.cumsum(step) * length
    return crouched.replace(root_positions=root), standardize(skel.names), ground, length


@pytest.fixture(scope="module")
def locked():
    anim, names, ground, length = _sliding_biped()
    out, info = foot_lock(anim, names)
    return anim, out, info, names, ground, length


def _metrics(anim, contact, ground, length):
    return foot_contact_metrics(kinematics.world_positions(anim), contact, length, ground=ground)


def test_foot_lock_removes_skating_and_sliding(locked):
    anim, out, info, names, ground, length = locked
    contact = contact_joints(names, anim.skeleton.parents)
    assert [names[j] for j in contact] == ["Left Toe", "Right Toe"]
    assert info.contact_joints == contact and info.reason == ""
    before, after = _metrics(anim, contact, ground, length), _metrics(out, contact, ground, length)
    assert before.skate > 0.15 and before.slide > 0.01
    assert after.skate < 0.2 * before.skate
    assert after.slide < 0.2 * before.slide
    # Two segments per foot: the creep and the jitter (whose skating pops the median absorbed).
    spans = sorted({(s.start, s.stop) for s in info.segments})
    assert len(spans) == 2 and spans[0][0] <= 16 and spans[0][1] == 50 and spans[1][0] <= 67
    assert info.contacts[68:95].all()
    # Inside a segment the joint sits on its anchor: on the ground, at the mean horizontal position.
    pos = kinematics.world_positions(out)
    for s in info.segments:
        anchor = np.broadcast_to(s.anchor, (s.stop - s.start, 3))
        np.testing.assert_allclose(pos[s.start:s.stop, s.joint], anchor, atol=1e-3 * length)
        assert s.anchor[1] == pytest.approx(ground)
        horizontal = kinematics.world_positions(anim)[s.start:s.stop, s.joint][:, [0, 2]].mean(axis=0)
        np.testing.assert_allclose(np.array(s.anchor)[[0, 2]], horizontal)


def test_foot_lock_changes_only_leg_rotations_and_keeps_bone_lengths(locked):
    anim, out, info, names, ground, length = locked
    skel = anim.skeleton
    pos = kinematics.world_positions(out)
    bones = np.linalg.norm(pos[:, 1:] - pos[:, skel.parents[1:]], axis=-1)
    rest_lengths = np.broadcast_to(skel.bone_lengths[1:], bones.shape)
    np.testing.assert_allclose(bones, rest_lengths, rtol=0, atol=1e-9 * length)
    np.testing.assert_array_equal(out.root_positions, anim.root_positions)
    leg_chains = {int(skel.parents[j]) for j in info.contact_joints}
    leg_chains |= {int(skel.parents[p]) for p in list(leg_chains)}
    leg_chains |= {int(skel.parents[p]) for p in list(leg_chains)}
    assert len(leg_chains) == 6 and 0 not in leg_chains  # foot, shin, thigh of both legs; never the root
    others = [j for j in range(skel.num_joints) if j not in leg_chains]
    np.testing.assert_array_equal(out.rotations[:, others], anim.rotations[:, others])
    assert np.abs(out.rotations - anim.rotations).max() > 1e-3  # it did move the legs


def test_foot_lock_leaves_frames_away_from_contact_unchanged_and_blends_at_edges(locked):
    anim, out, info, names, ground, length = locked
    changed = info.changed_frames
    np.testing.assert_array_equal(out.rotations[~changed], anim.rotations[~changed])
    # The hops are contact-free: their frames beyond the 5-frame blends are bit-identical.
    assert not changed[0:8].any() and not changed[55:60].any()  # the landing at 65 is a contact
    # Linear blend over 5 frames before a segment (1/6 .. 5/6), 1 inside, back down after.
    start = min(s.start for s in info.segments)
    np.testing.assert_allclose(info.weights[start - 5:start + 1, 0], [1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6, 1.0])
    np.testing.assert_allclose(info.weights[50:56, 0], [5 / 6, 4 / 6, 3 / 6, 2 / 6, 1 / 6, 0.0])
    # No pop: without the blend the toe snaps onto its anchor in one frame (about 0.15 L, the
    # creep's offset); with it the step is spread over the blend frames.
    def largest_step(clip):
        pos = kinematics.world_positions(clip)[start - 6:start + 2, info.contact_joints[0]]
        return np.linalg.norm(np.diff(pos, axis=0), axis=-1).max() / length

    unblended, _ = foot_lock(anim, names, blend_frames=0)
    assert largest_step(unblended) > 0.12
    assert largest_step(out) < 0.7 * largest_step(unblended)


def test_foot_lock_pins_two_toes_that_share_one_leg():
    # One leg whose Foot carries two toes: both are contact joints with the same IK chain, so
    # they must be solved together. The root creeps 0.01 L per frame along x.
    names = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToe1", "LeftToe2"]
    offsets = [(0, 1.0, 0), (0.1, -0.05, 0), (0, -0.45, 0.08), (0, -0.42, -0.08), (0.03, -0.08, 0.1),
               (-0.03, -0.08, 0.1)]
    skel, _ = Skeleton.from_parents([-1, 0, 1, 2, 3, 3], offsets, names)
    frames = 30
    q = np.zeros((frames, 6, 4))
    q[..., 0] = 1.0
    root = np.tile([0.0, 1.0, 0.0], (frames, 1))
    root[:, 0] += 0.01 * np.arange(frames)
    anim = Animation(skel, q, root, 30.0)
    std = standardize(names)
    assert contact_joints(std, skel.parents) == (4, 5)
    out, info = foot_lock(anim, std)
    pos = kinematics.world_positions(out)
    for s in info.segments:
        assert (s.start, s.stop) == (0, frames)
        np.testing.assert_allclose(pos[:, s.joint], np.broadcast_to(s.anchor, (frames, 3)), atol=1e-3)
    assert info.max_error < 1e-3


def test_foot_lock_without_contact_joints_returns_the_clip_unchanged():
    rig = zoo.make_rig("snake", np.random.default_rng(0))
    clip = zoo.make_clip(rig, "slither", np.random.default_rng(1), frames=20).animation
    out, info = foot_lock(clip, standardize(rig.skeleton.names))
    assert out is clip and info.contact_joints == () and "no contact joints" in info.reason
    assert not info.changed_frames.any()


def test_foot_lock_rejects_bad_input(locked):
    anim, _, _, names, _, _ = locked
    with pytest.raises(FootLockError) as e:
        foot_lock(anim, names[:-1])
    assert isinstance(e.value, UnimateError) and isinstance(e.value, ValueError)
    bad = anim.replace()
    nan = anim.rotations.copy()
    nan[3, 2] = np.nan
    object.__setattr__(bad, "rotations", nan)  # past Animation's own NaN check
    with pytest.raises(FootLockError, match="NaN"):
        foot_lock(bad, names)
    with pytest.raises(FootLockError):
        foot_lock(anim, names, filter_window=4)


def test_contact_segments_median_filter_and_minimum_length():
    assert contact_segments([0, 0, 1, 0, 0, 0, 0]) == []  # an isolated touch is noise
    assert contact_segments([1, 1, 1, 0, 1, 1, 1]) == [(0, 7)]  # a one-frame pop is filled
    # Alternating labels leave a 3-frame run (kept) and a 1-frame run (dropped as too short).
    alternating = [1, 0, 1, 0, 1, 0, 1, 0, 0, 0]
    assert contact_segments(alternating, min_frames=1) == [(0, 3), (4, 5)]
    assert contact_segments(alternating) == [(0, 3)]
    assert contact_segments([1, 1, 0, 0, 0, 0, 0], window=1) == []  # 2 frames < 3


# --- Contacts found on generated motion: feet by topology, sliding feet, a generated clip -------

FOX_WALK = Path(__file__).parent / "data" / "foot_lock" / "fox_walk.bvh"  # tests/data/foot_lock/measure.py


def _drifting_walk(drift=0.05):
    """A zoo biped walk whose whole body drifts `drift` L per frame along x, so the planted feet
    slide twice as fast as the metrics' skate threshold (0.025 L per frame)."""
    rig = zoo.make_rig("biped", np.random.default_rng(3))
    clip = zoo.make_clip(rig, "walk", np.random.default_rng(5), frames=60).animation
    length = rest_root_height(rig.skeleton.rest_positions)
    root = clip.root_positions.copy()
    root[:, 0] += drift * length * np.arange(clip.num_frames)
    return clip.replace(root_positions=root), standardize(rig.skeleton.names), length


def test_contacts_are_found_on_feet_that_slide_faster_than_the_skate_threshold():
    anim, names, length = _drifting_walk()
    pos = kinematics.world_positions(anim)
    feet = contact_joints(names, anim.skeleton.parents)
    h, d = heights_and_displacements(pos, feet, length)
    assert not ((h < 0.05) & (d < 0.025)).any()  # the fixed thresholds see no contact at all
    labels = detect_contacts(pos, feet, length, ground=motion_floor(pos))
    stance = h < 0.01  # the scripted walk's planted frames (sliding at 0.05 L per frame)
    assert (labels & stance).sum() >= 0.8 * stance.sum()
    assert not (labels & (h > CONTACT_OFF)).any()  # a raised foot is never in contact
    out, info = foot_lock(anim, names)
    before, after = _metrics(anim, feet, 0.0, length), _metrics(out, feet, 0.0, length)
    assert len(info.segments) >= 4 and before.skate > 0.9 and after.skate < 0.4 * before.skate
    assert after.slide < 0.5 * before.slide


def test_contact_hysteresis_enters_low_and_leaves_above_the_upper_height():
    # One stationary joint (the root stays 1 L up): out, in (0.05 < 0.08), wobbling between the
    # two heights (kept), up (left), back to the wobble height (not re-entered).
    heights = np.array([0.3] * 5 + [0.05] * 5 + [0.12] * 5 + [0.3] * 5 + [0.12] * 5)
    pos = np.zeros((len(heights), 2, 3))
    pos[:, 0, 1] = 1.0
    pos[:, 1, 1] = heights
    labels = detect_contacts(pos, [1], 1.0)[:, 0]
    np.testing.assert_array_equal(labels, np.isin(np.arange(len(heights)) // 5, [1, 2]))
    # A foot that moves faster than its own median speed does not enter contact.
    moving = pos.copy()
    moving[5:10, 1, 0] = np.cumsum(np.full(5, 0.2))
    assert not detect_contacts(moving, [1], 1.0)[5:10, 0].any()


def test_feet_are_found_by_topology_when_named_as_hands():
    anim = io.load_bvh(FOX_WALK)
    std = standardize(anim.skeleton.names)
    named = contact_joints(std, anim.skeleton.parents)
    assert [std[j] for j in named] == ["Left Toe", "Right Toe"]  # the fox's front feet are 'Hand'/'Finger'
    pos = kinematics.world_positions(anim)
    floor = motion_floor(pos)
    feet = find_feet(pos, anim.skeleton.parents, clip_length_unit(pos, anim.skeleton.rest_positions, floor),
                     ground=floor, named=named, excluded=not_feet(std))
    assert sorted(std[j] for j in feet) == ["Left Finger", "Left Toe", "Right Finger", "Right Toe"]


def test_foot_lock_on_a_generated_walk_reduces_skating_and_moves_nothing_else():
    """The bundled default model's own fox walk (seed 0, grounded, not locked)."""
    anim = io.load_bvh(FOX_WALK)
    std = standardize(anim.skeleton.names)
    out, report = lock_and_measure(anim, std)
    info = report.infos[0]
    assert len(info.contact_joints) == 4 and report.segments >= 4
    assert report.after.skate <= 0.7 * report.before.skate  # at least 30% less skating
    assert report.after.slide < report.before.slide
    pos, before = kinematics.world_positions(out), kinematics.world_positions(anim)
    par = anim.skeleton.parents
    np.testing.assert_allclose(np.linalg.norm(pos[:, 1:] - pos[:, par[1:]], axis=-1),
                               np.linalg.norm(before[:, 1:] - before[:, par[1:]], axis=-1),
                               rtol=0, atol=1e-9 * info.root_height)
    np.testing.assert_array_equal(out.root_positions, anim.root_positions)
    outside = ~info.changed_frames
    assert outside.any()
    np.testing.assert_array_equal(out.rotations[outside], anim.rotations[outside])
    np.testing.assert_array_equal(pos[outside], before[outside])
    # Only the feet's IK chains (up to three joints above each foot) ever change.
    chains = {int(p) for j in info.contact_joints for p in _ancestors(par, j)[:3]}
    others = [j for j in range(anim.skeleton.num_joints) if j not in chains]
    np.testing.assert_array_equal(out.rotations[:, others], anim.rotations[:, others])


def _ancestors(parents, joint):
    out = []
    while joint != 0 and parents[joint] != 0:
        joint = int(parents[joint])
        out.append(joint)
    return out
