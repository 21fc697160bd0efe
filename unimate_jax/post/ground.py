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

Held root frames (keyframes, in-betweening, chain overlaps, the kept root of an edit) are never
moved. With `ramp` = 0 a clip with any held root frame is not shifted at all (only free frames
going through the floor are raised). With `ramp` > 0 (what decoding uses, `GROUND_RAMP`) every
run of free frames between held ones is grounded on its own floor: its shift to the ground level
fades in with a raised cosine over `ramp` frames from each held frame next to it, so held frames
stay bit-exact, the root height stays continuous at them, and generated frames away from them
stand on the ground instead of floating or sinking with the model's root.
"""
from __future__ import annotations

import numpy as np

from unimate_jax import kinematics

GROUND_RAMP = 10  # frames (1/3 s at 30 fps) over which a free run's shift fades in from a held frame
_MIN_RUN = 4  # free runs shorter than this have no floor of their own (only the no-penetration raise)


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


def clamp_to_ground(animation, ground: float | None = None, up: int = 1, *, hold_root=None,
                    ramp: int = 0):
    """The clip grounded at `ground`: its floor shifted there, then no joint below it.

    Args:
      animation: an `Animation` (y up unless `up` says otherwise).
      ground: the ground level (`ground_level`); None = the rest pose's lowest joint.
      hold_root: optional (T,) bool, frames whose root must not move (returned bit-exact).
      ramp: with held frames: 0 = no shift (only free frames going below `ground` are raised);
        > 0 = each run of free frames shifted so that its own floor is at `ground`, the shift
        fading in over `ramp` frames from the held frames next to it (module docstring).
    Returns:
      (clip, lift) with lift (T,) the per-frame amount added to the root height (0 where held).
    """
    skel = animation.skeleton
    level = float(skel.rest_positions[:, up].min()) if ground is None else float(ground)
    pos = kinematics.world_positions(animation)
    held = np.zeros(animation.num_frames, bool) if hold_root is None else np.asarray(hold_root, bool)
    if not held.any():
        shift = np.full(animation.num_frames, level - motion_floor(pos, up))
    elif ramp > 0:
        shift = run_shifts(pos[..., up].min(axis=1), held, level, int(ramp))
    else:
        shift = np.zeros(animation.num_frames)
    low = pos[..., up].min(axis=1) + shift  # (T,)
    lift = np.where(held, 0.0, shift + np.maximum(level - low, 0.0))
    root = animation.root_positions.copy()
    root[:, up] = np.where(held, root[:, up], root[:, up] + lift)
    return animation.replace(root_positions=root), lift


def run_shifts(low, held, level: float, ramp: int) -> np.ndarray:
    """(T,) vertical shift of every free frame: per run of free frames [a, b) between held ones,
    (level - its floor) times a weight that rises from 0 at a held neighbour to 1 `ramp` frames
    away (raised cosine); 0 at held frames and on runs shorter than `_MIN_RUN`.

    low: (T,) lowest joint height per frame; held: (T,) bool."""
    low, held = np.asarray(low, np.float64), np.asarray(held, bool)
    n = len(low)
    out = np.zeros(n)
    free = np.flatnonzero(~held)
    if not len(free):
        return out
    breaks = np.flatnonzero(np.diff(free) > 1)
    for run in np.split(free, breaks + 1):
        a, b = int(run[0]), int(run[-1]) + 1
        if b - a < _MIN_RUN:
            continue
        floor = motion_floor(low[a:b, None, None], 0)
        t = np.arange(a, b)
        dist = np.full(b - a, np.inf)
        if a > 0:  # held frame a - 1 on the left
            dist = np.minimum(dist, t - (a - 1))
        if b < n:  # held frame b on the right
            dist = np.minimum(dist, b - t)
        w = 0.5 * (1.0 - np.cos(np.pi * np.minimum(dist / ramp, 1.0)))
        out[a:b] = (level - floor) * w
    return out


def raise_out_of_floor(animation, level: float, transform, frames=None, hold_root=None):
    """A source-frame clip whose frames go below `level` (a height in the canonical frame
    `transform`, a `motion.CanonicalTransform`) raised to it along the canonical up axis; for
    edits made after grounding (the seam blends of chained clips). Only the root moves; frames
    in `hold_root` (T,) bool and outside `frames` (indices; default all) are left as they are."""
    t = animation.num_frames
    sel = np.zeros(t, bool)
    sel[np.arange(t) if frames is None else np.asarray(frames, int)] = True
    if hold_root is not None:
        sel &= ~np.asarray(hold_root, bool)
    if not sel.any():
        return animation
    heights = transform.apply(kinematics.world_positions(animation))[..., 1].min(axis=1)
    lift = np.where(sel, np.maximum(float(level) - heights, 0.0), 0.0)
    if not lift.any():
        return animation
    # A canonical rise of d is a source displacement of d * G[1] / scale (the yaw keeps y).
    root = animation.root_positions + (lift / transform.scale)[:, None] * np.asarray(transform.up)[1]
    return animation.replace(root_positions=root)


def rig_ground_level(rig, clip=None) -> float:
    """`ground_level` of a prepared rig (`inference.Rig`) in its canonical frame (y up).

    clip: a source-frame `Animation` on the rig's skeleton (the motion an application holds
    values of): its floor. None: the floor of the asset's first clip when it has one, else the
    canonical rest pose's lowest joint."""
    if clip is None:
        clips = getattr(getattr(rig, "asset", None), "animations", None) or []
        if clips and clips[0].num_frames > 0 and clips[0].skeleton.num_joints == rig.num_joints:
            clip = clips[0]
    positions = None
    if clip is not None and clip.num_frames > 0:
        # Every canonical frame of a rig shares its up axis and scale and adds no height, so the
        # rest frame's transform gives the height in any request's frame.
        positions = rig.canonical.transform.apply(kinematics.world_positions(clip))
    return ground_level(rig.canonical_skeleton.rest_positions, positions, up=1)
