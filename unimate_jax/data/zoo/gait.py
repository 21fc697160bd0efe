"""Stepping with planted feet: the leg motion of the zoo's walks, runs and turns.

Each leg follows a foot-placement profile over its gait cycle: in stance its foot moves back
relative to the hip, linearly in time, at exactly the root speed (so it stays still on the
ground), and in swing it lifts, returns forward and settles. Upright legs (bipeds, quadrupeds,
birds) solve hip and knee for the ankle in the sagittal plane and keep the foot's rest
orientation; sprawled legs (insects, spiders, crabs) sweep about +y and extend or retract in their
own vertical plane. The root speed comes from the same stride: 2 half-stride freq / duty.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from unimate_jax.data.zoo.pose import Pose, smootherstep
from unimate_jax.data.zoo.rigs import Chain, ZooRig, ZooError, unit

WALK_DUTY, RUN_DUTY = 0.6, 0.5  # duty factor: the fraction of a gait cycle a foot is on the ground
_SWING_HOLD = 0.1  # fraction of the swing at each end where the foot only rises / settles


def _step_profile(phi, duty: float):
    """Foot placement over one gait cycle (stance on [0, duty), swing on [duty, 1)).

    Returns (x (T,), bump (T,)): the foot's forward offset relative to the hip in half-strides
    (+1 at touch-down, falling linearly to -1 at lift-off, so a hip that advances one cycle's
    travel 2 / duty half-strides per cycle leaves the foot still on the ground), and the swing's
    lift in [0, 1]. In the world the swinging foot rises, moves forward by one cycle's travel with
    zero velocity at both ends (smootherstep), and settles.
    """
    phi = np.mod(phi, 1.0)
    stance = phi < duty
    s = np.clip((phi - duty) / (1.0 - duty), 0.0, 1.0)
    advance = np.where(stance, 0.0, smootherstep((s - _SWING_HOLD) / (1.0 - 2 * _SWING_HOLD)))
    return 1.0 + (2.0 / duty) * (advance - phi), np.where(stance, 0.0, np.sin(np.pi * s))


def _two_link(u1, u2, target, bend: float):
    """Planar two-bone IK: rotations (d0, d1) of bones u1 (2,), u2 (2,) that put the chain's end at
    `target` (T, 2); d0 turns the whole chain, d1 the second bone relative to the first (radians,
    counter-clockwise). `bend` is the sign of the elbow (the rest pose's where it has one)."""
    l1, l2 = np.linalg.norm(u1), np.linalg.norm(u2)
    d = np.clip(np.linalg.norm(target, axis=-1), abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
    elbow = bend * np.arccos(np.clip((d * d - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0))
    a1 = np.arctan2(target[:, 1], target[:, 0]) - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
    a_u1, a_u2 = np.arctan2(u1[1], u1[0]), np.arctan2(u2[1], u2[0])
    rest_elbow = np.angle(np.exp(1j * (a_u2 - a_u1)))
    return a1 - a_u1, elbow - rest_elbow


@dataclasses.dataclass(frozen=True)
class _LegGeometry:
    """A leg's rest geometry in its stepping plane (first coordinate forward or outward, second up).

    Upright legs plant their ankle (`joints[2]`; the bones below keep their rest orientation in
    the world, so toes stay flat), sprawled legs their tip (`joints[-1]`). `u1`, `u2` are the
    IK's two bones (hip -> knee -> planted joint; a sprawled leg's second bone is rigid to its
    tip), `foot` the planted joint's rest position relative to the hip, in 3-D.
    """

    upright: bool
    u1: np.ndarray
    u2: np.ndarray
    foot: np.ndarray
    bend: float

    @property
    def reach(self) -> float:
        """Upright: hip-to-ankle distance; sprawled: horizontal hip-to-tip distance."""
        return float(np.hypot(self.foot[2], self.foot[1]) if self.upright else np.hypot(self.foot[0], self.foot[2]))


def _leg_geometry(rig: ZooRig, leg: Chain) -> _LegGeometry:
    rest = rig.skeleton.rest_positions
    j = leg.joints
    if len(j) < 3:
        raise ZooError(f"a {rig.family} leg needs at least 3 joints to step, got {len(j)}")
    planted = j[2] if leg.upright else j[-1]
    foot = rest[planted] - rest[j[0]]
    if leg.upright:  # sagittal plane: (z forward, y up)
        plane = lambda v: np.array([v[2], v[1]])
    else:  # the leg's vertical plane: (horizontal distance outward, y up)
        out = unit((foot[0], 0.0, foot[2]), (leg.side, 0.0, 0.0))
        plane = lambda v: np.array([v @ out, v[1]])
    u1, u2 = plane(rest[j[1]] - rest[j[0]]), plane(rest[planted] - rest[j[1]])
    cross = u1[0] * u2[1] - u1[1] * u2[0]
    # A straight rest leg bends like a knee: the lower bone folds backward (clockwise).
    bend = float(np.sign(cross)) if abs(cross) > 1e-6 * np.linalg.norm(u1) * np.linalg.norm(u2) else -1.0
    return _LegGeometry(bool(leg.upright), u1, u2, foot, bend)


def half_stride(rig: ZooRig, amp: float) -> float:
    """The foot's travel each side of its rest place, for a leg swing of `amp` radians.

    The shortest leg sets it (every leg plants its foot at the same root speed); sprawled legs
    sweep 60 % as far and stay within 95 % of their reach.
    """
    legs = [_leg_geometry(rig, leg) for leg in rig.group("legs")]
    half = math.sin(amp) * min(g.reach for g in legs) * (1.0 if legs[0].upright else 0.6)
    for g in legs:
        if not g.upright:  # the tip must stay reachable at either end of the sweep
            span = 0.95 * (np.linalg.norm(g.u1) + np.linalg.norm(g.u2))
            radial = math.sqrt(max(span ** 2 - g.foot[1] ** 2, 0.0))
            half = min(half, math.sqrt(max(radial ** 2 - g.foot[0] ** 2, 0.0)) - abs(g.foot[2]))
    return max(half, 0.0)


def step_legs(p: Pose, freq: float, phase: float, half: float, lift: float = 0.6,
              duty: float = WALK_DUTY) -> float:
    """Steps every leg of `p.rig` with planted feet; returns the root speed they are matched to.

    Args:
      p: the pose track (legs turn in their rest frames, the root height is offset).
      freq, phase: gait cycles per second and the phase at t = 0 (each leg adds its own).
      half: the half-stride (`half_stride`): a planted foot moves 2 half back relative to the hip
        over the stance, at the root speed 2 half freq / duty.
      lift: swing height, in units of 0.25 leg reach (upright) or hip-to-tip depth (sprawled).
      duty: the fraction of a cycle a foot is on the ground.
    Upright legs solve hip and knee for the ankle (the foot keeps its rest orientation); the root
    height follows the legs, so the most stretched one is never straighter than at rest. Sprawled
    legs sweep about +y and extend or retract in their vertical plane; the body stays level.
    """
    legs = p.rig.group("legs")
    geo = [_leg_geometry(p.rig, leg) for leg in legs]
    prof = [_step_profile(freq * p.t + phase + leg.phase - 0.25, duty) for leg in legs]
    # Root height offset (T,): the highest hip every upright leg reaches from its foot's place.
    root_dy = np.zeros_like(p.t)
    upright = [(g, x, bump) for g, (x, bump) in zip(geo, prof) if g.upright]
    if upright:
        root_dy = np.min([np.sqrt(np.maximum(g.reach ** 2 - (g.foot[2] + half * x) ** 2, 0.0)) + g.foot[1]
                          + lift * 0.25 * g.reach * bump for g, x, bump in upright], axis=0)
    for leg, g, (x, bump) in zip(legs, geo, prof):
        j = leg.joints
        fwd = g.foot[2] + half * x  # the planted joint's place, forward of the hip
        if g.upright:
            height = g.foot[1] - root_dy + lift * 0.25 * g.reach * bump
            d0, d1 = _two_link(g.u1, g.u2, np.stack([fwd, height], -1), g.bend)
            p.turn(j[0], leg.swing_axis, d0)
            p.turn(j[1], leg.swing_axis, d1)
            p.turn(j[2], leg.swing_axis, -(d0 + d1))  # the foot keeps its rest orientation
        else:
            height = np.broadcast_to(g.foot[1] + lift * 0.25 * abs(g.foot[1]) * bump, fwd.shape)
            d0, d1 = _two_link(g.u1, g.u2, np.stack([np.hypot(g.foot[0], fwd), height], -1), g.bend)
            p.turn(j[0], leg.lift_axis, d0)
            p.turn(j[1], leg.lift_axis, d1)
            # Yaw about +y: a horizontal direction at angle atan2(z, x) turns to atan2(z, x) - yaw.
            p.turn(j[0], (0.0, 1.0, 0.0), np.arctan2(g.foot[2], g.foot[0]) - np.arctan2(fwd, g.foot[0]))
    p.root[:, 1] += root_dy
    return 2.0 * half * freq / duty
