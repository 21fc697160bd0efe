"""Foot-contact metrics: how much the contact joints slide (appendix, foot sliding).

Contact joints, heights h and displacements d come from `unimate_jax.contact` (lengths in rest
root heights L, displacements per 30 FPS frame; a joint is near the ground when h < 0.05 and a
near-ground frame skates when d > 0.025).

- skating ratio (Skate, GMD): P[d > 0.025 | h < 0.05] over the contact joints' frames;
- sliding distance (Slide, MANN): mean over near-ground frames of d * (2 - 2^(h / 0.05)), in L
  (the paper's table prints it in units of 10^-2 L, i.e. 100x these values).
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from unimate_jax import kinematics
from unimate_jax.contact import (HEIGHT_THRESHOLD, REFERENCE_FPS, SKATE_THRESHOLD, FootContactError,
                                 contact_joints, ground_height, heights_and_displacements, rest_root_height)

__all__ = ["FootContactMetrics", "foot_contact_metrics", "skating_ratio", "sliding_distance",
           "animation_foot_contact", "mean_foot_contact",
           # detection, from `unimate_jax.contact`
           "FootContactError", "HEIGHT_THRESHOLD", "SKATE_THRESHOLD", "REFERENCE_FPS", "contact_joints",
           "ground_height", "heights_and_displacements", "rest_root_height"]


@dataclasses.dataclass(frozen=True)
class FootContactMetrics:
    """Skate (a ratio), Slide (in L) and the number of near-ground joint-frames behind them.

    Both are NaN when no contact joint comes near the ground (a clip entirely in the air).
    """

    skate: float
    slide: float
    near_ground: int

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def foot_contact_metrics(positions, contact, root_height: float, *, ground: float = 0.0, up: int = 1,
                         fps: float = REFERENCE_FPS, height_threshold: float = HEIGHT_THRESHOLD,
                         skate_threshold: float = SKATE_THRESHOLD) -> FootContactMetrics:
    """Skating ratio and height-weighted sliding distance of one clip (module docstring).

    Args:
      positions: (T, J, 3) world joint positions, T >= 2.
      contact: (C,) contact joint indices (`contact_joints`).
      root_height: L, the rest root height (`rest_root_height`), in the unit of positions.
      ground: ground-plane height along `up` (`ground_height` of the rest pose).
      fps: the clip's frame rate (displacements are measured per 30 FPS frame).
    """
    h, d = heights_and_displacements(positions, contact, root_height, ground=ground, up=up, fps=fps)
    h, d = h[1:], d[1:]  # frame 0 has no displacement of its own
    near = h < height_threshold
    n = int(near.sum())
    if n == 0:
        return FootContactMetrics(float("nan"), float("nan"), 0)
    skate = float((d[near] > skate_threshold).sum()) / n
    # MANN's weight: 1 at the threshold height, 2 on the ground, more below it (penetration).
    weight = 2.0 - np.power(2.0, h[near] / height_threshold)
    slide = float(np.mean(d[near] * weight))
    return FootContactMetrics(skate, slide, n)


def skating_ratio(positions, contact, root_height: float, **kw) -> float:
    """Fraction of near-ground contact-joint frames that skate (`foot_contact_metrics`)."""
    return foot_contact_metrics(positions, contact, root_height, **kw).skate


def sliding_distance(positions, contact, root_height: float, **kw) -> float:
    """Height-weighted horizontal drift per near-ground frame, in L (`foot_contact_metrics`)."""
    return foot_contact_metrics(positions, contact, root_height, **kw).slide


def animation_foot_contact(animation, standard_names: Sequence[str], *, up: int = 1,
                           **kw) -> FootContactMetrics:
    """`foot_contact_metrics` of an `Animation`: contact joints, ground and L from its rest pose."""
    skel = animation.skeleton
    contact = contact_joints(standard_names, skel.parents)
    if not contact:
        raise FootContactError("the rig has no contact joints (no Foot/Toe/Ball/Paw/Hoof/Pastern "
                               "joint names); foot contact is undefined for it")
    rest = skel.rest_positions
    return foot_contact_metrics(kinematics.world_positions(animation), contact, rest_root_height(rest, up),
                                ground=ground_height(rest, up), up=up, fps=animation.fps, **kw)


def mean_foot_contact(metrics: Sequence[FootContactMetrics]) -> FootContactMetrics:
    """Average over sequences (the paper's table), skipping clips with no near-ground frame."""
    kept = [m for m in metrics if m.near_ground > 0]
    if not kept:
        return FootContactMetrics(float("nan"), float("nan"), 0)
    return FootContactMetrics(float(np.mean([m.skate for m in kept])), float(np.mean([m.slide for m in kept])),
                              int(sum(m.near_ground for m in kept)))
