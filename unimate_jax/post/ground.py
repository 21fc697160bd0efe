"""Grounding: a generated clip stands where its asset stands, judged from the motion itself.

A generated clip's root height is the least accurate part of the small default model (it floats
and sinks from frame to frame), and a rest pose is no guide to where a clip stands: Truebones
BVH files have OFFSET poses that are not standing poses (the bundled chicken's lowest rest joint
is 14 units above where its clip walks), and a rig may lie flat in its bind pose. So:

- the floor of a clip (`motion_floor`) is where its feet are in contact, i.e. where its lowest
  point dwells: the per-frame lowest joint heights are sorted, the shortest interval holding
  half of them is found (the densest half: planted feet, whatever frame-to-frame jitter the root
  has), and the floor is their median. Hops, flight phases and stumbles below the floor, up to
  half of the clip, do not move it;
- an asset's ground level (`ground_level`) is the floor of its own clip when it has one (where
  the source clip stands), else its rest pose's lowest joint;
- `clamp_to_ground` shifts the whole clip vertically so that its floor is at the ground level,
  then raises the frames where a joint would still go below it (no penetration). Only the root
  height changes: rotations, bone lengths and horizontal motion are untouched.

Held root frames (keyframes, in-betweening, chain overlaps) are never moved: with any held root
frame the held poses fix the height (no shift), and only the free frames are raised where they
go through the floor.
"""
from __future__ import annotations

import numpy as np

def motion_floor(positions, up: int = 1) -> float:
    """Floor of a clip: the median of the densest half of its per-frame lowest heights (docstring).

    Args:
      positions: (T, J, 3) world joint positions.
    Returns:
      the floor height along `up`.
    """
    low = np.sort(np.asarray(positions, dtype=np.float64)[..., up].min(axis=1))  # (T,)
    k = (len(low) + 1) // 2
    width = low[k - 1:] - low[:len(low) - k + 1]
    i = int(np.argmin(width))
    return float(np.median(low[i:i + k]))


def ground_level(rest_positions, clip_positions=None, up: int = 1) -> float:
    """Where an asset stands: the floor of its own clip ((T, J, 3) `clip_positions`, the source
    motion) when given, else the lowest joint of its rest pose ((J, 3) `rest_positions`)."""
    if clip_positions is not None and np.asarray(clip_positions).shape[0] > 0:
        return motion_floor(clip_positions, up)
    return float(np.asarray(rest_positions, dtype=np.float64)[:, up].min())


def clamp_to_ground(animation, ground: float | None = None, up: int = 1, *, hold_root=None):
    """The clip grounded at `ground`: its floor shifted there, then no joint below it.

    Args:
      animation: an `Animation` (y up unless `up` says otherwise).
      ground: the ground level (`ground_level`); None = the rest pose's lowest joint.
      hold_root: optional (T,) bool, frames whose root must not move (returned bit-exact); with
        any held frame the clip is not shifted, only free frames going below `ground` are raised.
    Returns:
      (clip, lift) with lift (T,) the per-frame amount added to the root height (0 where held).
    """
    from unimate_jax import kinematics

    skel = animation.skeleton
    level = float(skel.rest_positions[:, up].min()) if ground is None else float(ground)
    pos = kinematics.world_positions(animation)
    held = np.zeros(animation.num_frames, bool) if hold_root is None else np.asarray(hold_root, bool)
    shift = 0.0 if held.any() else level - motion_floor(pos, up)
    low = pos[..., up].min(axis=1) + shift  # (T,)
    lift = np.where(held, 0.0, shift + np.maximum(level - low, 0.0))
    root = animation.root_positions.copy()
    root[:, up] = np.where(held, root[:, up], root[:, up] + lift)
    return animation.replace(root_positions=root), lift


def rig_ground_level(rig) -> float:
    """`ground_level` of a prepared rig (`inference.Rig`) in its canonical frame (y up): the floor
    of the asset's first clip when it has one, else the canonical rest pose's lowest joint."""
    from unimate_jax import kinematics

    clips = getattr(getattr(rig, "asset", None), "animations", None) or []
    clip = None
    if clips and clips[0].num_frames > 0 and clips[0].skeleton.num_joints == rig.num_joints:
        # Every canonical frame of a rig shares its up axis and scale and adds no height, so the
        # rest frame's transform gives the height in any request's frame.
        clip = rig.canonical.transform.apply(kinematics.world_positions(clips[0]))
    return ground_level(rig.canonical_skeleton.rest_positions, clip, up=1)
