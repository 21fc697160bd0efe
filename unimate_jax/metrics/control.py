"""Text-control figures of one clip: does it do what the prompt asked, and is it physically sane.

All lengths are in body heights (the rest pose's vertical extent, floored at a tenth of its
largest extent so a flat rig such as a snake does not divide by ~0), so rigs of any size and unit
compare. y is up (the canonical frame; the zoo and glTF are y-up).

- `travel`: horizontal distance of the root from the first to the last frame;
- `lift`: the root's highest rise above its first-frame height;
- `articulation`: mean per-frame joint rotation change in degrees (0 for a frozen pose);
- `jitter`: mean over frames and joints of |p_{t+1} - 2 p_t + p_{t-1}|, the second difference of
  the world joint positions at 30 fps, in 10^-2 body heights: smooth motion changes its velocity
  little from frame to frame (the zoo's scripted walks score 1.3-1.9, its jumps 0.3-0.9, standing
  0.01-0.04), frame-to-frame noise about 1.7x its own per-frame displacement;
- `penetration`: how far the lowest joint goes below the rest pose's lowest point (the ground);
- `bone_error`: the largest relative change of a bone length along the clip;
- `finite`: no NaN or inf anywhere.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from unimate_jax import kinematics


@dataclasses.dataclass(frozen=True)
class ControlFigures:
    travel: float
    lift: float
    articulation: float
    jitter: float
    penetration: float
    bone_error: float
    finite: bool

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


BODY_HEIGHT_FLOOR = 0.1  # fraction of the largest rest extent; only flat rigs (snakes) reach it


def body_height(skeleton) -> float:
    """Vertical extent of the rest pose, at least BODY_HEIGHT_FLOOR of its largest extent.

    Every zoo family but the snake stands taller than 0.2 of its length, so the floor changes
    only rigs that lie flat, whose vertical extent is ~0 and would turn centimetres into 1e9.
    """
    extent = np.ptp(skeleton.rest_positions, axis=0)  # (3,)
    return max(float(extent[1]), BODY_HEIGHT_FLOOR * float(extent.max()), 1e-9)


def control_figures(animation) -> ControlFigures:
    """The figures of one `Animation` (module docstring), lengths in body heights."""
    skel = animation.skeleton
    finite = bool(np.isfinite(animation.rotations).all() and np.isfinite(animation.root_positions).all())
    if not finite:
        return ControlFigures(np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, False)
    h = body_height(skel)
    pos = kinematics.world_positions(animation)  # (T, J, 3)
    root = animation.root_positions
    travel = float(np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]])) / h
    lift = float(max(root[:, 1].max() - root[0, 1], 0.0)) / h
    q = animation.rotations
    if q.shape[0] > 1:
        dots = np.abs(np.sum(q[1:] * q[:-1], axis=-1)).clip(0.0, 1.0)
        articulation = float(np.degrees(2 * np.arccos(dots)).mean())
    else:
        articulation = 0.0
    if pos.shape[0] > 2:
        jitter = 100.0 * float(np.linalg.norm(pos[2:] - 2.0 * pos[1:-1] + pos[:-2], axis=-1).mean()) / h
    else:
        jitter = 0.0
    ground = float(skel.rest_positions[:, 1].min())
    penetration = float(max(ground - pos[..., 1].min(), 0.0)) / h
    rest_len = skel.bone_lengths[1:]
    bones = np.linalg.norm(pos[:, 1:] - pos[:, skel.parents[1:]], axis=-1)
    ok = rest_len > 1e-9
    bone_error = float(np.abs(bones[:, ok] / rest_len[ok] - 1.0).max()) if ok.any() else 0.0
    return ControlFigures(travel, lift, articulation, jitter, penetration, bone_error, True)
