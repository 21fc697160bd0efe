"""Ground clamp: no joint below the floor, by raising the root where one would go through it.

A generated clip's root height is the least accurate part of the small default model (it floats
and sinks by a few percent of the body height from frame to frame). Raising the whole pose by
exactly the depth of the lowest joint below the floor, frame by frame, removes ground
penetration without touching any rotation, bone length or horizontal motion. The floor is the
lowest point of the rest pose (zoo rigs and typical assets stand on it). Foot locking (contact
detection + IK, the appendix's post-process) is a separate, later step.
"""
from __future__ import annotations

import numpy as np


def clamp_to_ground(animation, ground: float | None = None, up: int = 1):
    """The clip with root heights raised so that min over joints of height >= `ground`.

    Args:
      animation: an `Animation` (y up unless `up` says otherwise).
      ground: floor height; None = the rest pose's lowest joint.
    Returns:
      (clip, lift) with lift (T,) the per-frame amount added to the root height (>= 0).
    """
    from unimate_jax import kinematics

    skel = animation.skeleton
    floor = float(skel.rest_positions[:, up].min()) if ground is None else float(ground)
    low = kinematics.world_positions(animation)[..., up].min(axis=1)  # (T,)
    lift = np.maximum(floor - low, 0.0)
    root = animation.root_positions.copy()
    root[:, up] += lift
    return animation.replace(root_positions=root), lift
