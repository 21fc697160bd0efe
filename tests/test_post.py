"""Grounding (`post.ground`): a clip stands where its asset stands, judged from the motion itself."""
from pathlib import Path

import numpy as np
import pytest

from unimate_jax import io, kinematics
from unimate_jax import rotations as rot
from unimate_jax.data import zoo
from unimate_jax.post import clamp_to_ground, ground_level, motion_floor

CHICKEN = Path(__file__).resolve().parents[1] / "unimate_jax/assets/truebones_chicken/Chicken_Walk.bvh"


def _walk(family="biped", frames=40, seed=0):
    rig = zoo.make_rig(family, np.random.default_rng(seed))
    return rig, zoo.make_clip(rig, "walk", np.random.default_rng(seed + 1), frames=frames).animation


def test_motion_floor_is_where_the_lowest_point_dwells_not_where_it_hops():
    rig, clip = _walk()
    pos = kinematics.world_positions(clip)
    assert motion_floor(pos) == pytest.approx(0.0, abs=0.02 * rig.height)  # the zoo walks on y = 0
    hop = pos.copy()
    hop[:15, :, 1] += 0.5 * rig.height  # 15 of 40 frames in the air, 3 sunk below the floor
    hop[20:23, :, 1] -= 0.3 * rig.height
    assert motion_floor(hop) == pytest.approx(motion_floor(pos), abs=0.02 * rig.height)
    assert motion_floor(pos + [0, 7.0, 0]) == pytest.approx(motion_floor(pos) + 7.0)


def test_a_hovering_clip_is_brought_down_to_the_ground_rigidly():
    rig, clip = _walk()
    up = clip.replace(root_positions=clip.root_positions + [0, 0.4 * rig.height, 0])
    grounded, lift = clamp_to_ground(up, 0.0)
    before, after = kinematics.world_positions(up), kinematics.world_positions(grounded)
    # The raise-only clamp of old left it hovering; now the floor is at the ground level.
    assert motion_floor(after) == pytest.approx(0.0, abs=1e-9)
    assert after[..., 1].min() >= -1e-9  # and no frame goes through it
    np.testing.assert_array_equal(grounded.rotations, up.rotations)
    np.testing.assert_array_equal(after[..., [0, 2]], before[..., [0, 2]])
    np.testing.assert_allclose(after - before, np.broadcast_to(lift[:, None, None] * [0, 1.0, 0], after.shape),
                               atol=1e-9)
    assert np.all(lift < 0)  # every frame moved down


def test_held_root_frames_stay_bit_exact():
    rig, clip = _walk()
    sunk = clip.replace(root_positions=clip.root_positions - [0, 0.2 * rig.height, 0])
    held = np.zeros(clip.num_frames, bool)
    held[[0, 1, 39]] = True
    grounded, lift = clamp_to_ground(sunk, 0.0, hold_root=held)
    np.testing.assert_array_equal(grounded.root_positions[held], sunk.root_positions[held])
    np.testing.assert_array_equal(grounded.rotations, sunk.rotations)
    assert np.all(lift[held] == 0) and np.all(lift[~held] >= 0)  # no shift: only raised out of the floor
    low = kinematics.world_positions(grounded)[..., 1].min(axis=1)
    assert low[~held].min() >= -1e-9 and low[held].max() < -0.1 * rig.height


def _lying(rig, clip):
    """The rig with its rest pose turned to lie flat on the floor (every offset rotated 90
    degrees about x, the lowest rest joint on y = 0) and the same motion on it (world poses
    unchanged: local rotations conjugated, the root's turned back)."""
    skel = clip.skeleton
    r = rot.axis_angle_to_quat(np.array([np.pi / 2, 0.0, 0.0]))
    offsets = skel.offsets.copy()
    offsets[1:] = rot.quat_apply(r[None], offsets[1:])
    offsets[0, 1] -= skel.with_offsets(offsets).rest_positions[:, 1].min()
    lying = skel.with_offsets(offsets)
    inv = rot.quat_conj(r)
    q = rot.quat_mul(rot.quat_mul(r[None, None], clip.rotations), inv[None, None])
    q[:, 0] = rot.quat_mul(clip.rotations[:, 0], inv[None])
    return clip.replace(skeleton=lying, rotations=q)


def test_a_rig_whose_rest_pose_lies_flat_grounds_on_its_motion():
    rig, clip = _walk("quadruped")
    lying = _lying(rig, clip)
    rest = lying.skeleton.rest_positions
    assert rest[:, 1].min() == pytest.approx(0.0, abs=1e-9) and np.ptp(rest[:, 1]) > 1.5 * np.ptp(rest[:, 2])
    np.testing.assert_allclose(kinematics.world_positions(lying), kinematics.world_positions(clip), atol=1e-9)
    # The model's root is a poor guess of where such a rig stands: here 0.6 of its height too high.
    floating = lying.replace(root_positions=lying.root_positions + [0, 0.6 * rig.height, 0])
    grounded, _ = clamp_to_ground(floating)  # the ground level: the lowest rest joint (on the floor)
    np.testing.assert_allclose(kinematics.world_positions(grounded), kinematics.world_positions(clip),
                               atol=0.02 * rig.height)


def test_ground_level_is_where_the_source_clip_stands_not_the_offset_pose():
    source = io.load(CHICKEN)
    rest = source.skeleton.rest_positions
    assert rest[:, 1].min() > 14.0  # the Truebones OFFSET pose is not a standing pose
    level = ground_level(rest, kinematics.world_positions(source.animations[0]))
    assert abs(level) < 0.1  # the clip stands on y = 0 (the chicken is about 16 units tall)
    assert ground_level(rest) == pytest.approx(rest[:, 1].min())


@pytest.fixture(scope="module")
def chicken_walk():
    """The bundled chicken animated by the bundled default model (one compile, 16 frames)."""
    from unimate_jax.inference.animator import Animator

    animator = Animator.load()
    return animator.animate(str(CHICKEN), "walks forward", frames=16, seed=0)[0]


def test_the_default_models_chicken_stands_on_the_floor_of_its_source_clip(chicken_walk):
    source = io.load(CHICKEN).animations[0]
    src = kinematics.world_positions(source)
    height = np.ptp(src[..., 1])
    low = kinematics.world_positions(chicken_walk)[..., 1].min(axis=1)
    # Before the fix every frame's lowest joint was at y >= 14.2 (the OFFSET pose's floor).
    assert low.min() >= motion_floor(src) - 1e-6 * height  # nothing below the floor
    assert np.median(low) - motion_floor(src) < 0.05 * height  # standing on it, not hovering
