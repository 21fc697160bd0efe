"""Post-processes: the ground clamp."""
import numpy as np

from unimate_jax import kinematics
from unimate_jax.post import clamp_to_ground


def test_clamp_raises_only_frames_below_the_floor_and_keeps_the_rest(random_animation):
    anim = random_animation(7, num_joints=6, num_frames=10)
    floor = float(anim.skeleton.rest_positions[:, 1].min())
    clamped, lift = clamp_to_ground(anim)
    pos, before = kinematics.world_positions(clamped), kinematics.world_positions(anim)
    assert pos[..., 1].min() >= floor - 1e-9
    low = before[..., 1].min(axis=1)
    np.testing.assert_allclose(lift, np.maximum(floor - low, 0))
    np.testing.assert_array_equal(clamped.rotations, anim.rotations)
    np.testing.assert_allclose(pos[..., [0, 2]], before[..., [0, 2]])       # horizontal untouched
    np.testing.assert_allclose(pos - before, np.broadcast_to(lift[:, None, None] * [0, 1, 0], pos.shape),
                               atol=1e-9)                                   # a rigid vertical shift
    assert (lift == 0).any() or (low < floor).all()
