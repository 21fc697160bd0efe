"""The procedural skeleton zoo: parameterised skeleton families and scripted, captioned motions.

The real corpora (Truebones, Mixamo, Objaverse-XL) are not reachable offline, so the zoo is the
CPU-scale stand-in: ten skeleton families with standard (Mixamo / 3ds Max Biped / Truebones style)
joint names and fifteen scripted motions, written out as BVH through the real `save_bvh` plus a
`captions.json` in the caption-file format of `unimate_jax.data.captions`, so that training data
goes through the same import and curation path as real data.

World frame of every clip: y up, the character faces +z, its left side is +x (so the facing rule
`proj_xz(e_y x (right - left))` gives +z). Motions are written as local rotations + a root
trajectory and are visibly what their captions say: `walk` translates the root along +z with
alternating leg swings, `turn_left` yaws the root counter-clockwise seen from above (positive
rotation about +y), `jump` lifts the root, `stand_still` keeps the root in place and only breathes.

Everything is deterministic given the seed: each (family, variant, clip) draws from its own
`numpy.random.default_rng([seed, crc32(family), variant, clip])`, so the same seed writes
byte-identical files whatever subset of families is requested.

Layout written by `make_zoo(out)`:
    out/<family>_<k>/<motion>_<i>.bvh
    out/captions.json   {"<family>_<k>/<motion>_<i>.bvh": ["caption", ...], ...}
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import re
import zlib
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_json
from unimate_jax.skeleton import Skeleton

FPS = 30.0
LEFT, RIGHT, CENTRE = 1, -1, 0


class ZooError(UnimateError, ValueError):
    """Unknown family or motion, or bad zoo arguments."""


# ============================================================================ skeletons
@dataclasses.dataclass(frozen=True)
class Limb:
    """A chain of joints (BFS indices, proximal first) that moves as one unit.

    Attributes:
      joints: BFS indices of the chain's joints, proximal first.
      side: +1 left (+x), -1 right (-x), 0 centre.
      phase: gait phase offset in cycles [0, 1).
      direction: (3,) unit rest direction from the first joint to the chain tip.
    """

    joints: tuple[int, ...]
    side: int
    phase: float
    direction: tuple[float, float, float]

    @property
    def swing_axis(self) -> np.ndarray:
        """Axis whose positive rotation moves the chain tip forward (+z): d x z."""
        return _unit(np.cross(self.direction, (0.0, 0.0, 1.0)), (-1.0, 0.0, 0.0))

    @property
    def lift_axis(self) -> np.ndarray:
        """Axis whose positive rotation raises the chain tip (+y): d x y."""
        return _unit(np.cross(self.direction, (0.0, 1.0, 0.0)), (0.0, 0.0, 1.0))

    @property
    def upright(self) -> bool:
        """True for legs that hang down (biped/quadruped), False for sprawled (insect) legs."""
        return self.direction[1] < -0.8


@dataclasses.dataclass(frozen=True)
class Rig:
    """One skeleton of a family with the joint groups its motions drive.

    Attributes:
      family: family name (the unit of balanced sampling).
      skeleton: BFS-ordered skeleton in the zoo frame (y up, facing +z).
      groups: group name -> limbs ("legs", "arms", "spine", "neck", "tail", "wings", "fins",
        "pincers", "links", "gripper", "body_front", "body_back").
      facing: the kind of facing pair the names give: "lateral", "body_axis" or "empty".
      height: rest height of the root above the ground.
      size: a characteristic length (leg length, body length) for speeds and amplitudes.
      style: the naming style of the joint names (`NAME_STYLES`, or "builder").
    """

    family: str
    skeleton: Skeleton
    groups: dict
    facing: str
    height: float
    size: float
    style: str = "builder"

    def group(self, name: str) -> tuple[Limb, ...]:
        return self.groups.get(name, ())


def _unit(v, fallback) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.asarray(fallback, np.float64)


class _Builder:
    """Collects joints by name in any order, then builds the BFS skeleton and the limbs."""

    def __init__(self):
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[tuple] = []
        self.ends: list[tuple[int, tuple]] = []
        self.limbs: dict[str, list[tuple[list[int], int, float]]] = {}

    def add(self, name: str, parent: int | None, offset, end=None) -> int:
        self.names.append(name)
        self.parents.append(-1 if parent is None else parent)
        self.offsets.append(tuple(float(v) for v in offset))
        k = len(self.names) - 1
        if end is not None:
            self.ends.append((k, tuple(float(v) for v in end)))
        return k

    def chain(self, names: Sequence[str], parent: int, offsets, end=None) -> list[int]:
        out = []
        for i, (n, off) in enumerate(zip(names, offsets)):
            parent = self.add(n, parent, off, end if i == len(names) - 1 else None)
            out.append(parent)
        return out

    def limb(self, group: str, joints: list[int], side: int = CENTRE, phase: float = 0.0):
        self.limbs.setdefault(group, []).append((joints, side, phase))

    def build(self, family: str, facing: str, size: float) -> Rig:
        skel, order = Skeleton.from_parents(self.parents, self.offsets, self.names, self.ends)
        if family != "fish":  # stand the rest pose on the floor: lowest joint or end site at y = 0
            rest = skel.rest_positions
            low = min([rest[:, 1].min()] + [rest[j, 1] + off[1] for j, off in skel.end_sites])
            offsets = skel.offsets.copy()
            offsets[0, 1] -= low
            skel = skel.with_offsets(offsets)
        new_of_old = np.empty(len(order), np.int64)
        new_of_old[order] = np.arange(len(order))
        rest = skel.rest_positions
        ends = dict(skel.end_sites)
        groups = {}
        for group, limbs in self.limbs.items():
            out = []
            for joints, side, phase in limbs:
                idx = tuple(int(new_of_old[j]) for j in joints)
                tip = rest[idx[-1]] + np.asarray(ends.get(idx[-1], (0.0, 0.0, 0.0)))
                d = _unit(tip - rest[idx[0]], (0.0, -1.0, 0.0))
                out.append(Limb(idx, side, phase, tuple(float(v) for v in d)))
            groups[group] = tuple(out)
        return Rig(family, skel, groups, facing, float(rest[0, 1]), float(size))


def _side_name(style: str, side: int, part: str) -> str:
    """Side-marked joint names in one of the common rig conventions."""
    l = side == LEFT
    if style == "mixamo":
        return ("Left" if l else "Right") + part
    if style == "bip":
        return f"Bip01_{'L' if l else 'R'}_{part}"
    if style == "prefix":
        return f"{'L' if l else 'R'}_{part}"
    return f"{part}_{'L' if l else 'R'}"  # suffix style


def _biped(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.8, 1.25)
    prefix = "mixamorig:" if rng.random() < 0.5 else ""
    thigh, shin = 44 * s * rng.uniform(0.9, 1.1), 42 * s * rng.uniform(0.9, 1.1)
    ankle, foot = 8 * s, 14 * s
    hip_w = 9 * s * rng.uniform(0.85, 1.15)
    n_spine = int(rng.integers(2, 4))
    spine_len = 48 * s * rng.uniform(0.9, 1.1) / n_spine
    hips = b.add(prefix + "Hips", None, (0, thigh + shin + ankle + 4 * s, 0))
    spine = b.chain([prefix + "Spine" + (str(i) if i else "") for i in range(n_spine)], hips,
                    [(0, 6 * s if i == 0 else spine_len, 0) for i in range(n_spine)])
    neck = b.chain([prefix + "Neck", prefix + "Head"], spine[-1], [(0, spine_len, 0), (0, 9 * s, 0)],
                   end=(0, 18 * s, 0))
    b.limb("spine", spine)
    b.limb("neck", neck)
    upper, fore, hand = 28 * s * rng.uniform(0.9, 1.1), 25 * s * rng.uniform(0.9, 1.1), 8 * s
    for side in (LEFT, RIGHT):
        x = side  # left is +x
        leg = b.chain([prefix + _side_name("mixamo", side, p) for p in ("UpLeg", "Leg", "Foot", "ToeBase")],
                      hips, [(x * hip_w, -4 * s, 0), (0, -thigh, 0), (0, -shin, 0), (0, -ankle, foot)],
                      end=(0, 0, 6 * s))
        b.limb("legs", leg, side, 0.0 if side == LEFT else 0.5)
        arm = b.chain([prefix + _side_name("mixamo", side, p) for p in ("Shoulder", "Arm", "ForeArm", "Hand")],
                      spine[-1], [(x * 4 * s, spine_len * 0.85, 0), (x * 12 * s, 0, 0),
                                  (x * upper, 0, 0), (x * fore, 0, 0)], end=(x * hand, 0, 0))
        b.limb("arms", arm[1:], side, 0.5 if side == LEFT else 0.0)
    return b.build("biped", "lateral", thigh + shin)


def _quadruped(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.6, 1.6)
    leg = 40 * s * rng.uniform(0.8, 1.2)
    body = 60 * s * rng.uniform(0.8, 1.3)
    n_spine, n_tail, n_neck = int(rng.integers(2, 4)), int(rng.integers(2, 6)), int(rng.integers(1, 3))
    hips = b.add("Hips", None, (0, leg * 1.05, 0))
    spine = b.chain(["Spine" + (str(i) if i else "") for i in range(n_spine)], hips,
                    [(0, 0.02 * body, body / n_spine) for _ in range(n_spine)])
    neck = b.chain(["Neck" + (str(i) if i else "") for i in range(n_neck)] + ["Head"], spine[-1],
                   [(0, 0.25 * body / n_neck, 0.12 * body / n_neck)] * n_neck + [(0, 0.1 * body, 0.08 * body)],
                   end=(0, 0, 0.22 * body))
    tail = b.chain(["Tail" + (str(i) if i else "") for i in range(n_tail)], hips,
                   [(0, 0.02 * body, -0.6 * body / n_tail) for _ in range(n_tail)], end=(0, 0, -0.1 * body))
    b.limb("spine", spine)
    b.limb("neck", neck)
    b.limb("tail", tail)
    w = 0.16 * body
    thigh, shin, foot = 0.42 * leg, 0.4 * leg, 0.18 * leg
    for side in (LEFT, RIGHT):
        hind = b.chain([_side_name("bip", side, p) for p in ("Thigh", "Calf", "Foot", "Toe0")], hips,
                       [(side * w, -0.05 * leg, 0), (0, -thigh, -0.05 * leg), (0, -shin, 0.04 * leg),
                        (0, -foot + 0.05 * leg, 0.08 * leg)], end=(0, 0, 0.08 * leg))
        front = b.chain([_side_name("bip", side, p) for p in ("UpperArm", "Forearm", "Hand", "Finger0")],
                        spine[-1], [(side * w, -0.05 * leg, 0), (0, -thigh, 0.03 * leg), (0, -shin, -0.02 * leg),
                                    (0, -foot + 0.03 * leg, 0.08 * leg)], end=(0, 0, 0.08 * leg))
        # Trot: diagonal pairs in phase.
        b.limb("legs", hind, side, 0.0 if side == LEFT else 0.5)
        b.limb("legs", front, side, 0.5 if side == LEFT else 0.0)
    return b.build("quadruped", "lateral", leg)


def _sprawled_legs(b: _Builder, rng, body: int, names: Callable[[int, int, int], str], n_per_side: int,
                   s: float, spread: tuple[float, float], phases: Callable[[int, int], float],
                   segs=(0.35, 0.5, 0.45), group="legs", length=None) -> None:
    """Adds insect/spider legs fanned from `spread` (degrees from +x, front to back)."""
    length = length or 30 * s * rng.uniform(0.85, 1.2)
    angles = np.linspace(spread[0], spread[1], n_per_side)
    for i, a in enumerate(angles):
        for side in (LEFT, RIGHT):
            ca, sa = math.cos(math.radians(a)), math.sin(math.radians(a))
            out = np.array([side * ca, 0.0, sa])
            root_off = out * 5 * s
            l0, l1, l2 = (length * f for f in segs)
            offs = [root_off, out * l0 + (0, 0.45 * l0, 0), out * l1 * 0.7 + (0, -0.55 * l1, 0),
                    out * l2 * 0.25 + (0, -0.95 * l2, 0)]
            joints = b.chain([names(side, i, k) for k in range(4)], body, offs, end=out * 0.1 * l2 + (0, -0.1 * l2, 0))
            b.limb(group, joints, side, phases(side, i))


def _hexapod(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.5, 1.5)
    body = b.add("Body", None, (0, 14 * s, 0))
    head = b.chain(["Head"], body, [(0, 1 * s, 12 * s)], end=(0, 0, 6 * s))
    for side in (LEFT, RIGHT):
        ant = b.chain([_side_name("prefix", side, "Antenna"), _side_name("prefix", side, "Antenna1")], head[0],
                      [(side * 2 * s, 2 * s, 5 * s), (side * 4 * s, 4 * s, 8 * s)], end=(side * 2 * s, 1 * s, 6 * s))
        b.limb("antennae", ant, side)
    abdomen = b.chain(["Abdomen", "Abdomen1"], body, [(0, 1 * s, -10 * s), (0, 0, -12 * s)], end=(0, 0, -8 * s))
    b.limb("tail", abdomen)
    parts = ("FrontLeg", "MiddleLeg", "HindLeg")
    # Tripod gait: L-front, R-middle, L-hind swing together.
    _sprawled_legs(b, rng, body, lambda side, i, k: _side_name("prefix", side, parts[i] + (str(k) if k else "")),
                   3, s, (40, -40), lambda side, i: 0.0 if (side == LEFT) == (i % 2 == 0) else 0.5)
    return b.build("hexapod", "lateral", 25 * s)


def _spider(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.5, 1.5)
    body = b.add("Body", None, (0, 16 * s, 0))
    head = b.chain(["Head"], body, [(0, 1 * s, 8 * s)], end=(0, 0, 4 * s))
    for side in (LEFT, RIGHT):
        b.chain([_side_name("prefix", side, "Fang")], head[0], [(side * 1.5 * s, -1 * s, 3 * s)], end=(0, -2 * s, 1 * s))
    abdomen = b.chain(["Abdomen", "Abdomen1"], body, [(0, 2 * s, -9 * s), (0, 1 * s, -14 * s)], end=(0, 0, -6 * s))
    b.limb("tail", abdomen)
    parts = ("Thigh", "Calf", "Foot", "Toe")
    # Alternating tetrapod gait; 3ds Max Biped style names with a chain index, as in Truebones spiders.
    _sprawled_legs(b, rng, body, lambda side, i, k: f"Bip01_{'L' if side == LEFT else 'R'}_{parts[k]}_{i + 1}",
                   4, s, (55, -55), lambda side, i: 0.0 if (side == LEFT) == (i % 2 == 0) else 0.5,
                   segs=(0.45, 0.6, 0.5))
    return b.build("spider", "lateral", 30 * s)


def _crab(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.5, 1.5)
    body = b.add("Body", None, (0, 12 * s, 0))
    for side in (LEFT, RIGHT):
        b.chain([_side_name("prefix", side, "Eye")], body, [(side * 3 * s, 3 * s, 7 * s)], end=(0, 3 * s, 0))
        pincer = b.chain([_side_name("prefix", side, p) for p in ("Pincer", "Pincer1", "Pincer2", "Claw")], body,
                         [(side * 6 * s, 0, 7 * s), (side * 6 * s, 2 * s, 5 * s), (side * 2 * s, 0, 9 * s),
                          (0, 0, 5 * s)], end=(0, 0, 5 * s))
        b.limb("pincers", pincer, side)
    n_legs = int(rng.integers(3, 5))
    _sprawled_legs(b, rng, body, lambda side, i, k: _side_name("prefix", side, f"Leg{i + 1}" + ("" if k == 0 else f"_{k}")),
                   n_legs, s, (20, -60), lambda side, i: 0.0 if (side == LEFT) == (i % 2 == 0) else 0.5)
    return b.build("crab", "lateral", 20 * s)


def _snake(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.5, 1.8)
    n_front, n_tail = int(rng.integers(3, 6)), int(rng.integers(4, 9))
    seg = 12 * s * rng.uniform(0.85, 1.15)
    root = b.add("Spine", None, (0, 2.5 * s, 0))
    front = b.chain(["Spine" + str(i + 1) for i in range(n_front)] + ["Neck", "Head"], root,
                    [(0, 0, seg)] * n_front + [(0, 0, seg * 0.8), (0, 0, seg * 0.6)], end=(0, 0, seg * 0.5))
    back = b.chain(["Tail" + (str(i) if i else "") for i in range(n_tail)], root,
                   [(0, 0, -seg)] * n_tail, end=(0, 0, -seg * 0.6))
    b.limb("body_front", front)
    b.limb("body_back", back)
    b.limb("tail", back)
    b.limb("neck", front[-3:])
    return b.build("snake", "body_axis", seg * (n_front + n_tail))


def _fish(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.5, 2.0)
    n_tail = int(rng.integers(2, 5))
    length = 50 * s * rng.uniform(0.8, 1.2)
    root = b.add("Body", None, (0, 60 * s, 0))
    head = b.chain(["Spine", "Head"], root, [(0, 0, 0.15 * length), (0, 0, 0.15 * length)], end=(0, 0, 0.12 * length))
    tail = b.chain(["Tail" + (str(i) if i else "") for i in range(n_tail)] + ["CaudalFin"], root,
                   [(0, 0, -0.45 * length / n_tail)] * n_tail + [(0, 0, -0.08 * length)], end=(0, 0, -0.12 * length))
    dorsal = b.chain(["DorsalFin"], root, [(0, 0.12 * length, -0.05 * length)], end=(0, 0.08 * length, -0.06 * length))
    b.limb("neck", head)
    b.limb("tail", tail)
    b.limb("dorsal", dorsal)
    for side in (LEFT, RIGHT):
        pec = b.chain([_side_name("suffix", side, "PectoralFin")], head[0],
                      [(side * 0.08 * length, -0.04 * length, 0)], end=(side * 0.12 * length, -0.03 * length, -0.05 * length))
        pel = b.chain([_side_name("suffix", side, "PelvicFin")], root,
                      [(side * 0.05 * length, -0.07 * length, -0.05 * length)], end=(side * 0.06 * length, -0.04 * length, -0.06 * length))
        b.limb("fins", pec, side, 0.0 if side == LEFT else 0.5)
        b.limb("fins", pel, side, 0.25 if side == LEFT else 0.75)
    return b.build("fish", "lateral", length)


def _bird(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.4, 1.6)
    leg = 20 * s * rng.uniform(0.8, 1.3)
    span = 35 * s * rng.uniform(0.8, 1.5)
    hips = b.add("Hips", None, (0, leg * 1.1, 0))
    spine = b.chain(["Spine", "Spine1"], hips, [(0, 3 * s, 5 * s), (0, 3 * s, 5 * s)])
    neck = b.chain(["Neck", "Neck1", "Head"], spine[-1], [(0, 5 * s, 2 * s), (0, 5 * s, 1 * s), (0, 3 * s, 1 * s)],
                   end=(0, 0, 7 * s))
    tail = b.chain(["Tail", "Tail1"], hips, [(0, 1 * s, -6 * s), (0, 0, -7 * s)], end=(0, 0, -6 * s))
    b.limb("spine", spine)
    b.limb("neck", neck)
    b.limb("tail", tail)
    for side in (LEFT, RIGHT):
        wing = b.chain([_side_name("prefix", side, p) for p in ("Wing", "Wing1", "Wing2")], spine[-1],
                       [(side * 3 * s, 1 * s, 0), (side * 0.35 * span, 0, -2 * s), (side * 0.35 * span, 0, -3 * s)],
                       end=(side * 0.3 * span, 0, -4 * s))
        b.limb("wings", wing, side)
        legs = b.chain([_side_name("prefix", side, p) for p in ("Thigh", "Calf", "Foot", "Toe")], hips,
                       [(side * 3 * s, -1 * s, 0), (0, -0.45 * leg, 0.05 * leg), (0, -0.5 * leg, -0.08 * leg),
                        (0, -0.15 * leg, 0.15 * leg)], end=(0, 0, 0.15 * leg))
        b.limb("legs", legs, side, 0.0 if side == LEFT else 0.5)
    return b.build("bird", "lateral", leg)


def _robot_arm(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.6, 1.6)
    n_links = int(rng.integers(2, 5))
    base = b.add("Base", None, (0, 0, 0))
    column = b.chain(["Turntable"], base, [(0, 10 * s, 0)])
    lens = [30 * s * rng.uniform(0.7, 1.2) for _ in range(n_links)]
    # An L-shaped rest pose: the first link up, the others reaching forward.
    offs = [(0, 12 * s, 0)] + [(0, lens[0], 0)] + [(0, 0, lens[i]) for i in range(1, n_links)]
    links = b.chain([f"Link{i + 1}" for i in range(n_links)] + ["Effector"], column[0], offs)
    grip_a = b.chain(["GripperA"], links[-1], [(2 * s, 0, 3 * s)], end=(0, 0, 5 * s))
    grip_b = b.chain(["GripperB"], links[-1], [(-2 * s, 0, 3 * s)], end=(0, 0, 5 * s))
    b.limb("links", links)
    b.limb("gripper", grip_a, 1)
    b.limb("gripper", grip_b, -1)
    return b.build("robot_arm", "empty", sum(lens))


def _desk_lamp(rng) -> Rig:
    b = _Builder()
    s = rng.uniform(0.6, 1.5)
    lower, upper = 25 * s * rng.uniform(0.8, 1.2), 22 * s * rng.uniform(0.8, 1.2)
    base = b.add("Base", None, (0, 2 * s, 0))
    arm = b.chain(["LowerArm", "UpperArm", "Head", "Bulb"], base,
                  [(0, 2 * s, 0), (0, lower * 0.9, lower * 0.4), (0, upper * 0.3, upper * 0.95), (0, -4 * s, 4 * s)],
                  end=(0, -2 * s, 2 * s))
    b.limb("links", arm)
    return b.build("desk_lamp", "empty", lower + upper)


FAMILY_BUILDERS: dict[str, Callable] = {
    "biped": _biped, "quadruped": _quadruped, "hexapod": _hexapod, "spider": _spider, "crab": _crab,
    "snake": _snake, "fish": _fish, "bird": _bird, "robot_arm": _robot_arm, "desk_lamp": _desk_lamp,
}
FAMILIES = tuple(FAMILY_BUILDERS)


# ============================================================================ naming styles
# The joint-naming conventions of the real ecosystems. A rig is built with the builder's names
# (side-marked as `LeftX`, `Bip01_L_X`, `L_X` or `X_L`), then re-spelled in one style, so a model
# trained on the zoo meets the spellings users' rigs have; the standardiser maps them back.
NAME_STYLES = ("mixamo", "max_biped", "truebones", "cmu", "blender", "unreal", "maya_hik", "unnamed")

_SIDE_FORMS = (re.compile(r"^(?:mixamorig:)?(Left|Right)(.+)$"), re.compile(r"^Bip01_([LR])_(.+)$"),
               re.compile(r"^([LR])_(.+)$"), re.compile(r"^(.+)_([LR])$"))


def split_side(name: str) -> tuple[int, str]:
    """A builder name -> (side, CamelCase part): 'Bip01_L_Thigh_2' -> (LEFT, 'Thigh_2')."""
    name = name.removeprefix("mixamorig:")
    for k, form in enumerate(_SIDE_FORMS):
        m = form.match(name)
        if m:
            side, part = (m.group(2), m.group(1)) if k == 3 else (m.group(1), m.group(2))
            return (LEFT if side[0] == "L" else RIGHT), part
    return CENTRE, name


def _snake_case(part: str) -> str:
    """'UpperArm1_2' -> 'upper_arm_01_02' (Unreal / Blender spelling)."""
    words = re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+", part)
    return "_".join(w.zfill(2) if w.isdigit() else w.lower() for w in words)


def style_name(style: str, side: int, part: str, index: int) -> str:
    """One joint's name in `style` (index: the joint's BFS index, for unnamed rigs)."""
    lr = {LEFT: "L", RIGHT: "R"}.get(side, "")
    if style == "unnamed":  # Blender's default bone names
        return "Bone" if index == 0 else f"Bone.{index:03d}"
    if style in ("mixamo", "cmu", "maya_hik"):
        prefix = {"mixamo": "mixamorig:", "cmu": "", "maya_hik": "Character1_"}[style]
        return prefix + {LEFT: "Left", RIGHT: "Right"}.get(side, "") + part
    if style == "max_biped":
        return " ".join(["Bip01", lr, part.replace("_", " ")] if lr else ["Bip01", part.replace("_", " ")])
    if style == "truebones":
        return f"Bip01_{lr}_{part}" if lr else f"BN_{part}"
    snake = _snake_case(part)
    if style == "blender":
        return f"{snake}.{lr}" if lr else snake
    if style == "unreal":
        return f"{snake}_{lr.lower()}" if lr else snake
    raise ZooError(f"unknown naming style {style!r}; choose from {', '.join(NAME_STYLES)}")


def restyle(rig: Rig, style: str) -> Rig:
    """The same rig with every joint name spelled in `style` (topology and motion untouched)."""
    raw = [style_name(style, *split_side(n), i) for i, n in enumerate(rig.skeleton.names)]
    if len(set(raw)) != len(raw):  # never expected; a collision would make an ambiguous rig
        raise ZooError(f"naming style {style!r} gives duplicate joint names on a {rig.family} rig")
    return dataclasses.replace(rig, skeleton=dataclasses.replace(rig.skeleton, names=raw), style=style)


def make_rig(family: str, rng: np.random.Generator, styles: Sequence[str] | None = None) -> Rig:
    """A random skeleton of `family` (proportions and chain lengths drawn from `rng`).

    styles: naming styles to draw from (None: keep the builder's names, as the zoo always did).
    """
    if family not in FAMILY_BUILDERS:
        raise ZooError(f"unknown zoo family {family!r}; choose from {', '.join(FAMILIES)}")
    rig = FAMILY_BUILDERS[family](rng)
    if styles:
        rig = restyle(rig, str(styles[int(rng.integers(len(styles)))]))
    return rig


# ============================================================================ motions
class _Pose:
    """Accumulates per-joint rotations and the root trajectory of one clip."""

    def __init__(self, rig: Rig, frames: int):
        self.rig = rig
        self.t = np.arange(frames) / FPS
        self.u = np.arange(frames) / max(frames - 1, 1)  # normalised time in [0, 1]
        self.rot = np.zeros((frames, rig.skeleton.num_joints, 4))
        self.rot[..., 0] = 1.0
        self.root = np.broadcast_to(rig.skeleton.offsets[0], (frames, 3)).copy()

    def turn(self, joint: int, axis, angle) -> None:
        """Applies a rotation of `angle(T,)` radians about `axis` after the existing ones."""
        angle = np.broadcast_to(np.asarray(angle, np.float64), self.t.shape)
        q = rot.axis_angle_to_quat(np.asarray(axis, np.float64)[None] * angle[:, None])
        self.rot[:, joint] = rot.quat_mul(q, self.rot[:, joint])

    def yaw_root(self, psi) -> None:
        self.turn(0, (0.0, 1.0, 0.0), psi)

    def animation(self, name: str) -> Animation:
        anim = Animation(self.rig.skeleton, rot.quat_normalize(self.rot), self.root, FPS, name=name)
        if self.rig.family == "robot_arm":
            return anim  # bolted to the floor
        # Scripted poses (crouches, lying down) may dip below the floor: lift those frames so the
        # lowest joint touches y = 0; frames already above it (flight phases) are untouched.
        from unimate_jax import kinematics
        low = kinematics.world_positions(anim)[..., 1].min(axis=1)
        root = self.root.copy()
        root[:, 1] += np.maximum(0.0, -low)
        return anim.replace(root_positions=root)


def _ease(x):
    """Smoothstep on [0, 1] (clipped)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _window(u, a, b):
    return _ease((u - a) / max(b - a, 1e-9))


def _gait(p: _Pose, phase_t, amp: float, lift: float = 0.6) -> None:
    """Steps every leg: swing forward/back by `amp` rad with its own phase, lift on the swing."""
    for leg in p.rig.group("legs"):
        th = 2 * np.pi * (phase_t + leg.phase)
        swing = amp * np.sin(th)
        raise_ = np.maximum(0.0, np.cos(th))  # swing phase: the foot moves forward
        if leg.upright:
            p.turn(leg.joints[0], leg.swing_axis, swing)
            if len(leg.joints) > 1:
                p.turn(leg.joints[1], leg.swing_axis, -lift * 1.6 * amp * raise_)
        else:
            p.turn(leg.joints[0], leg.lift_axis, lift * amp * raise_)
            # Horizontal sweep about +y: a left leg (+x) reaches +z for negative angles, a right one for positive.
            p.turn(leg.joints[0], (0.0, 1.0, 0.0), -leg.side * swing)


def _arm_swing(p: _Pose, phase_t, amp: float) -> None:
    for arm in p.rig.group("arms"):
        p.turn(arm.joints[0], arm.lift_axis, np.full_like(p.t, -1.2))  # arms down from the T-pose
        p.turn(arm.joints[0], (-1.0, 0.0, 0.0), amp * np.sin(2 * np.pi * (phase_t + arm.phase)))


def _breathe(p: _Pose, rng, amp=None, arms_down: bool = True) -> None:
    amp = amp if amp is not None else np.radians(rng.uniform(2.0, 4.0))
    f, ph = rng.uniform(0.3, 0.6), rng.uniform(0, 1)
    wave = amp * np.sin(2 * np.pi * (f * p.t + ph))
    chains = p.rig.group("spine") + p.rig.group("neck") + p.rig.group("tail") + p.rig.group("links")
    # Rigs without a spine (insects, spiders) breathe with the abdomen, so give it more swing.
    gain = 1.0 if p.rig.group("spine") or p.rig.group("neck") else 3.0
    for chain in chains:
        for k, j in enumerate(chain.joints):
            p.turn(j, (1.0, 0.0, 0.0), gain * wave * (0.5 + 0.5 * k / max(len(chain.joints), 1)))
    for group in ("wings", "fins", "antennae", "pincers"):
        for limb in p.rig.group(group):
            p.turn(limb.joints[0], limb.lift_axis, gain * wave * 0.8)
    # The whole body breathes too (rigs without a spine: insects, robots).
    p.turn(0, (1.0, 0.0, 0.0), 0.5 * wave)
    # Upward-only bob: the feet never go through the floor (which the grounding would undo).
    p.root[:, 1] += 0.015 * p.rig.size * (1 + np.sin(2 * np.pi * (f * p.t + ph + 0.25)))
    if arms_down:
        _arm_swing(p, np.zeros_like(p.t), 0.0)


def _chain_wave(p: _Pose, chain: Limb, amp, freq, phase, k_step=0.7, axis=(0.0, 1.0, 0.0), grow=True):
    n = len(chain.joints)
    for k, j in enumerate(chain.joints):
        scale = (0.4 + 0.6 * (k + 1) / n) if grow else 1.0
        p.turn(j, axis, amp * scale * np.sin(2 * np.pi * (freq * p.t + phase) - k * k_step))


def _locomote(p: _Pose, rng, speed_scale: float, run: bool) -> float:
    """walk / run: gait + root moving along +z at a speed matched to the stride."""
    amp = np.radians(rng.uniform(22, 32) * (1.3 if run else 1.0))
    freq = rng.uniform(0.9, 1.3) * speed_scale * (1.6 if run else 1.0)
    phase = rng.uniform(0, 1)
    ph = freq * p.t + phase
    _gait(p, ph, amp, lift=0.9 if run else 0.6)
    _arm_swing(p, ph, amp * 0.8)
    stride = 2 * p.rig.size * math.sin(amp) * (1.0 if p.rig.group("legs")[0].upright else 0.6)
    speed = stride * freq
    p.root[:, 2] += speed * p.t
    bob = 0.03 * p.rig.size * (2.0 if run else 1.0)
    p.root[:, 1] += bob * np.cos(4 * np.pi * ph)
    for spine in p.rig.group("spine"):
        if run:
            p.turn(spine.joints[0], (1.0, 0.0, 0.0), np.full_like(p.t, np.radians(10)))
    for tail in p.rig.group("tail"):
        _chain_wave(p, tail, np.radians(6), 2 * freq, phase)
    return speed


def _walk(p, rng, opts):
    return {"speed": _locomote(p, rng, opts.get("speed", 1.0), run=False)}


def _run(p, rng, opts):
    return {"speed": _locomote(p, rng, opts.get("speed", 1.0), run=True)}


def _turn(direction: int):
    def motion(p: _Pose, rng, opts):
        total = np.radians(rng.uniform(60, 150)) * direction  # + = counter-clockwise from above
        start, end = rng.uniform(0.0, 0.15), rng.uniform(0.75, 1.0)
        psi = total * _window(p.u, start, end)
        p.yaw_root(psi)
        freq, amp = rng.uniform(0.9, 1.3), np.radians(rng.uniform(10, 18))
        if p.rig.group("legs"):
            _gait(p, freq * p.t, amp)
            _arm_swing(p, freq * p.t, amp * 0.6)
        # A little forward drift along the current heading; snakes and fish bend into the turn.
        v = 0.15 * p.rig.size * rng.uniform(0.5, 1.0)
        dpsi = np.gradient(psi, p.t) if len(p.t) > 1 else np.zeros_like(psi)
        heading = np.stack([np.sin(psi), np.zeros_like(psi), np.cos(psi)], -1)
        p.root += np.cumsum(heading * v / FPS, axis=0) - heading[:1] * v / FPS
        for chain in p.rig.group("body_back") + (p.rig.group("tail") if p.rig.family == "fish" else ()):
            for j in chain.joints:
                p.turn(j, (0.0, 1.0, 0.0), -0.15 * dpsi / max(len(chain.joints), 1))
        if p.rig.family == "fish":
            _chain_wave(p, p.rig.group("tail")[0], np.radians(10), 1.5, rng.uniform(0, 1))
        return {"angle": float(np.degrees(total))}
    return motion


def _jump(p: _Pose, rng, opts):
    forward = rng.random() < 0.5
    height = p.rig.size * rng.uniform(0.3, 0.6)
    dist = p.rig.size * rng.uniform(0.6, 1.2) if forward else 0.0
    a, b = rng.uniform(0.2, 0.3), rng.uniform(0.6, 0.7)
    crouch = _window(p.u, 0.0, a) * (1 - _window(p.u, a, a + 0.05)) + _window(p.u, b, b + 0.05) * (1 - _window(p.u, b + 0.1, 1.0))
    s = np.clip((p.u - a) / (b - a), 0.0, 1.0)
    drop = 0.2 * p.rig.size if p.rig.group("legs") else 0.0  # legless rigs crouch with their links
    p.root[:, 1] += height * 4 * s * (1 - s) - drop * crouch
    p.root[:, 2] += dist * _ease(s)
    bend = np.radians(35) * crouch
    for leg in p.rig.group("legs"):
        if leg.upright:
            p.turn(leg.joints[0], leg.swing_axis, bend)
            if len(leg.joints) > 1:
                p.turn(leg.joints[1], leg.swing_axis, -2 * bend)
            if len(leg.joints) > 2:
                p.turn(leg.joints[2], leg.swing_axis, bend)
        else:
            p.turn(leg.joints[0], leg.lift_axis, bend)
    for link in p.rig.group("links"):  # the lamp compresses its arm before the hop
        p.turn(link.joints[0], (1.0, 0.0, 0.0), bend)
        p.turn(link.joints[1], (1.0, 0.0, 0.0), -1.5 * bend)
    for arm in p.rig.group("arms"):
        p.turn(arm.joints[0], arm.lift_axis, -1.2 + 1.6 * (s > 0) * np.sin(np.pi * s))
    return {"height": height, "forward": forward}


def _stand_still(p, rng, opts):
    _breathe(p, rng)
    return {}


def _lie_down(p: _Pose, rng, opts):
    end = rng.uniform(0.55, 0.8)
    s = _window(p.u, 0.05, end)
    if p.rig.family == "biped":
        # Sit back, then lie on the back: the root pitches -90 degrees about +x and drops.
        p.turn(0, (1.0, 0.0, 0.0), -np.radians(88) * _window(p.u, 0.3, end))
        p.root[:, 1] = p.rig.height * (1 - s) + 0.12 * p.rig.height * s
        for leg in p.rig.group("legs"):
            knee = np.sin(np.pi * s) * np.radians(70)
            p.turn(leg.joints[0], leg.swing_axis, knee)
            p.turn(leg.joints[1], leg.swing_axis, -1.5 * knee)
        _arm_swing(p, np.zeros_like(p.t), 0.0)
    else:
        p.root[:, 1] = p.rig.height * (1 - 0.65 * s)
        for leg in p.rig.group("legs"):
            if leg.upright:  # fold the legs under the body
                p.turn(leg.joints[0], leg.swing_axis, np.radians(80) * s)
                p.turn(leg.joints[1], leg.swing_axis, -np.radians(160) * s)
            else:
                p.turn(leg.joints[0], leg.lift_axis, np.radians(40) * s)
        for neck in p.rig.group("neck"):
            p.turn(neck.joints[0], (1.0, 0.0, 0.0), np.radians(25) * s)
    return {}


def _wave(p: _Pose, rng, opts):
    side = LEFT if rng.random() < 0.5 else RIGHT
    freq = rng.uniform(1.2, 2.2)
    for arm in p.rig.group("arms"):
        if arm.side == side:
            up = _window(p.u, 0.0, 0.2) * (1 - _window(p.u, 0.85, 1.0))
            upper = rng.uniform(40, 60)
            p.turn(arm.joints[0], arm.lift_axis, np.radians(upper) * up)
            p.turn(arm.joints[1], arm.lift_axis, np.radians(90 - upper) * up)  # forearm upright
            p.turn(arm.joints[1], (0.0, 0.0, 1.0), np.radians(rng.uniform(20, 35)) * up
                   * np.sin(2 * np.pi * freq * p.t))
        else:
            p.turn(arm.joints[0], arm.lift_axis, np.full_like(p.t, -1.2))
    _breathe(p, rng, amp=np.radians(1.0), arms_down=False)
    return {"side": "left" if side == LEFT else "right"}


def _wag_tail(p: _Pose, rng, opts):
    freq, amp = rng.uniform(1.5, 3.0), np.radians(rng.uniform(15, 30))
    for tail in p.rig.group("tail"):
        _chain_wave(p, tail, amp, freq, rng.uniform(0, 1), k_step=0.5)
    for arm in p.rig.group("arms"):
        p.turn(arm.joints[0], arm.lift_axis, np.full_like(p.t, -1.2))
    return {}


def _flap_wings(p: _Pose, rng, opts):
    freq, amp = rng.uniform(2.0, 4.0), np.radians(rng.uniform(35, 60))
    rise = rng.random() < 0.5
    for wing in p.rig.group("wings"):
        for k, j in enumerate(wing.joints):
            p.turn(j, wing.lift_axis, amp * (1.0 if k == 0 else 0.4) * np.sin(2 * np.pi * freq * p.t - 0.6 * k))
    if rise:
        p.root[:, 1] += p.rig.size * rng.uniform(0.8, 1.6) * _ease(p.u)
    return {"rise": rise}


def _slither(p: _Pose, rng, opts):
    freq, amp = rng.uniform(0.8, 1.6), np.radians(rng.uniform(12, 22))
    phase = rng.uniform(0, 1)
    # Curvature wave travelling from head to tail; the chains meet at the root.
    front, back = p.rig.group("body_front")[0], p.rig.group("body_back")[0]
    n_front = len(front.joints)
    for k, j in enumerate(front.joints):
        s_from_head = n_front - k
        p.turn(j, (0.0, 1.0, 0.0), -amp * np.sin(2 * np.pi * (freq * p.t + phase) - 0.8 * s_from_head))
    for k, j in enumerate(back.joints):
        p.turn(j, (0.0, 1.0, 0.0), amp * np.sin(2 * np.pi * (freq * p.t + phase) - 0.8 * (n_front + 1 + k)))
    p.yaw_root(0.3 * amp * np.sin(2 * np.pi * (freq * p.t + phase) - 0.8 * n_front))
    speed = p.rig.size * rng.uniform(0.1, 0.25)
    p.root[:, 2] += speed * p.t
    return {"speed": speed}


def _swim(p: _Pose, rng, opts):
    freq, amp = rng.uniform(1.0, 2.5), np.radians(rng.uniform(12, 25))
    phase = rng.uniform(0, 1)
    for tail in p.rig.group("tail"):
        _chain_wave(p, tail, amp, freq, phase, k_step=0.6)
    p.yaw_root(0.25 * amp * np.sin(2 * np.pi * (freq * p.t + phase) + np.pi))
    for fin in p.rig.group("fins"):
        p.turn(fin.joints[0], fin.lift_axis, np.radians(20) * np.sin(2 * np.pi * (freq * p.t + fin.phase)))
    speed = p.rig.size * rng.uniform(0.4, 0.9) * freq / 1.5
    p.root[:, 2] += speed * p.t
    return {"speed": speed}


def _strike_forward(p: _Pose, rng, opts):
    a = rng.uniform(0.25, 0.4)
    b = a + rng.uniform(0.1, 0.15)
    coil = _window(p.u, 0.0, a) * (1 - _window(p.u, a, b))
    lunge = _window(p.u, a, b) * (1 - _window(p.u, b + 0.1, 1.0))
    if p.rig.family == "snake":
        front = p.rig.group("body_front")[0]
        for k, j in enumerate(front.joints[-4:]):
            p.turn(j, (1.0, 0.0, 0.0), -np.radians(25) * coil * (1 if k % 2 == 0 else -0.6))
        p.root[:, 2] += p.rig.size * rng.uniform(0.1, 0.2) * lunge
    for pincer in p.rig.group("pincers"):
        p.turn(pincer.joints[0], pincer.lift_axis, np.radians(30) * coil)
        p.turn(pincer.joints[0], (0.0, 1.0, 0.0) if pincer.side == RIGHT else (0.0, -1.0, 0.0),
               np.radians(30) * lunge)
        p.turn(pincer.joints[-1], (0.0, 1.0, 0.0), np.radians(25) * pincer.side * np.abs(np.sin(np.pi * lunge)))
        p.root[:, 2] += p.rig.size * 0.05 * lunge / len(p.rig.group("pincers"))
    return {}


def _rotate_base(p: _Pose, rng, opts):
    direction = 1 if rng.random() < 0.5 else -1
    total = np.radians(rng.uniform(60, 180)) * direction
    p.yaw_root(total * _window(p.u, rng.uniform(0, 0.2), rng.uniform(0.7, 1.0)))
    for link in p.rig.group("links")[:1]:
        p.turn(link.joints[1], (1.0, 0.0, 0.0), np.full_like(p.t, np.radians(rng.uniform(5, 20))))
    return {"angle": float(np.degrees(total))}


def _pick_and_place(p: _Pose, rng, opts):
    direction = 1 if rng.random() < 0.5 else -1
    links = p.rig.group("links")[0]
    reach = np.radians(rng.uniform(15, 25))
    down = (_window(p.u, 0.0, 0.15) * (1 - _window(p.u, 0.25, 0.4))
            + _window(p.u, 0.6, 0.75) * (1 - _window(p.u, 0.85, 1.0)))
    p.turn(links.joints[0], (1.0, 0.0, 0.0), reach * down)
    p.turn(links.joints[1], (1.0, 0.0, 0.0), 0.6 * reach * down)
    closed = _window(p.u, 0.15, 0.22) * (1 - _window(p.u, 0.75, 0.82))
    for g in p.rig.group("gripper"):
        p.turn(g.joints[0], (0.0, 1.0, 0.0), -g.side * np.radians(25) * closed)
    p.yaw_root(direction * np.radians(rng.uniform(60, 120)) * _window(p.u, 0.35, 0.6))
    return {"direction": direction}


@dataclasses.dataclass(frozen=True)
class MotionSpec:
    """A scripted motion: the function that writes it and caption paraphrases ({s} = subject)."""

    fn: Callable
    captions: Callable[[dict], tuple[str, ...]]


MOTIONS: dict[str, MotionSpec] = {
    "walk": MotionSpec(_walk, lambda i: ("{s} walks forward.", "{s} walks straight ahead.",
                                         "{s} moves forward at a steady walking pace.",
                                         "{s} is walking forward.", "{s} takes a few steps forward.")),
    "run": MotionSpec(_run, lambda i: ("{s} runs forward.", "{s} runs straight ahead quickly.",
                                       "{s} moves forward at a running pace.",
                                       "{s} is running forward fast.", "{s} sprints ahead.")),
    "turn_left": MotionSpec(_turn(1), lambda i: ("{s} turns to the left.", "{s} turns toward its left.",
                                                 "{s} rotates its body to face left.")),
    "turn_right": MotionSpec(_turn(-1), lambda i: ("{s} turns to the right.", "{s} turns toward its right.",
                                                   "{s} rotates its body to face right.")),
    "jump": MotionSpec(_jump, lambda i: (
        ("{s} jumps forward.", "{s} crouches and leaps forward.", "{s} springs forward and lands.",
         "{s} jumps.", "{s} leaps into the air.")
        if i.get("forward") else
        ("{s} jumps up in place.", "{s} crouches down and springs upward.", "{s} hops straight up and lands.",
         "{s} jumps.", "{s} leaps into the air."))),
    "stand_still": MotionSpec(_stand_still, lambda i: ("{s} stands still.", "{s} stays idle in place.",
                                                       "{s} rests in place, breathing slowly.",
                                                       "{s} stands in place without moving.",
                                                       "{s} is standing idle.")),
    "lie_down": MotionSpec(_lie_down, lambda i: ("{s} lies down.", "{s} lowers itself to the ground and lies down.",
                                                 "{s} gets down and rests on the ground.")),
    "wave": MotionSpec(_wave, lambda i: (f"{{s}} waves with its {i['side']} hand.",
                                         f"{{s}} raises its {i['side']} arm and waves.",
                                         "{s} waves hello in place.")),
    "wag_tail": MotionSpec(_wag_tail, lambda i: ("{s} wags its tail.", "{s} swings its tail from side to side.",
                                                 "{s} stands in place and wags its tail.")),
    "flap_wings": MotionSpec(_flap_wings, lambda i: (
        ("{s} flaps its wings and rises.", "{s} beats its wings and lifts off.", "{s} takes off flapping its wings.")
        if i.get("rise") else
        ("{s} flaps its wings in place.", "{s} beats its wings without moving.", "{s} stands and flaps its wings."))),
    "slither": MotionSpec(_slither, lambda i: ("{s} slithers forward.", "{s} glides forward with its body waving.",
                                               "{s} crawls forward in a wavy line.")),
    "swim": MotionSpec(_swim, lambda i: ("{s} swims forward.", "{s} swims ahead beating its tail.",
                                         "{s} moves forward through the water.")),
    "strike_forward": MotionSpec(_strike_forward, lambda i: ("{s} strikes forward.", "{s} lunges forward to attack.",
                                                             "{s} pulls back and snaps forward.")),
    "rotate_base": MotionSpec(_rotate_base, lambda i: (
        ("{s} rotates its base to the left.", "{s} turns its base counterclockwise.", "{s} swivels to the left.")
        if i["angle"] > 0 else
        ("{s} rotates its base to the right.", "{s} turns its base clockwise.", "{s} swivels to the right."))),
    "pick_and_place": MotionSpec(_pick_and_place, lambda i: (
        "{s} picks up an object and places it to the side.", "{s} reaches down, grabs something and moves it.",
        "{s} lifts an object, rotates and sets it down.")),
}

FAMILY_MOTIONS: dict[str, tuple[str, ...]] = {
    "biped": ("walk", "run", "turn_left", "turn_right", "jump", "stand_still", "lie_down", "wave"),
    "quadruped": ("walk", "run", "turn_left", "turn_right", "jump", "stand_still", "lie_down", "wag_tail"),
    "hexapod": ("walk", "run", "turn_left", "turn_right", "stand_still"),
    "spider": ("walk", "run", "turn_left", "turn_right", "jump", "stand_still"),
    "crab": ("walk", "turn_left", "turn_right", "stand_still", "strike_forward"),
    "snake": ("slither", "turn_left", "turn_right", "strike_forward", "stand_still"),
    "fish": ("swim", "turn_left", "turn_right", "stand_still"),
    "bird": ("walk", "jump", "flap_wings", "turn_left", "turn_right", "stand_still", "wag_tail"),
    "robot_arm": ("rotate_base", "pick_and_place"),
    "desk_lamp": ("rotate_base", "jump"),
}

SUBJECTS: dict[str, tuple[str, ...]] = {
    "biped": ("A person", "A humanoid character", "A biped", "A man", "A woman", "A character"),
    "quadruped": ("A four-legged animal", "A quadruped", "A dog-like animal", "A dog", "A horse", "A cat",
                  "A wolf"),
    "hexapod": ("An insect", "A six-legged insect", "A beetle-like bug", "A beetle", "An ant"),
    "spider": ("A spider", "An eight-legged spider", "A spider-like creature", "A tarantula"),
    "crab": ("A crab", "A crustacean", "A crab-like creature", "A lobster"),
    "snake": ("A snake", "A serpent", "A legless reptile", "A cobra"),
    "fish": ("A fish", "A swimming fish", "A fish-like creature", "A shark", "A goldfish"),
    "bird": ("A bird", "A two-legged bird", "A feathered bird", "A chicken", "A crow"),
    "robot_arm": ("A robot arm", "A robotic arm", "An industrial arm", "A manipulator"),
    "desk_lamp": ("A desk lamp", "A lamp", "An articulated lamp"),
}


@dataclasses.dataclass(frozen=True)
class ZooClip:
    """One generated clip: the animation and its caption paraphrases."""

    family: str
    motion: str
    animation: Animation
    captions: tuple[str, ...]
    info: dict


def make_clip(rig: Rig, motion: str, rng: np.random.Generator, frames: int = 90) -> ZooClip:
    """Scripts `motion` on `rig` with speed/amplitude/phase drawn from `rng`."""
    if motion not in MOTIONS:
        raise ZooError(f"unknown zoo motion {motion!r}; choose from {', '.join(MOTIONS)}")
    if motion not in FAMILY_MOTIONS[rig.family]:
        raise ZooError(f"motion {motion!r} does not apply to family {rig.family!r} "
                       f"(expected one of {', '.join(FAMILY_MOTIONS[rig.family])})")
    if frames < 2:
        raise ZooError(f"frames must be at least 2, got {frames}")
    spec = MOTIONS[motion]
    pose = _Pose(rig, frames)
    info = spec.fn(pose, rng, {"speed": float(rng.uniform(0.8, 1.25))}) or {}
    subjects = SUBJECTS[rig.family]
    start = int(rng.integers(len(subjects)))
    templates = spec.captions(info)
    # Subject paraphrases rotate over the templates, plus the bare verb phrase of the first one
    # ("walks forward."), the way users often write a prompt.
    captions = tuple(t.format(s=subjects[(start + k) % len(subjects)]) for k, t in enumerate(templates))
    captions += (templates[0].replace("{s} ", ""),)
    return ZooClip(rig.family, motion, pose.animation(motion), captions, info)


# ============================================================================ writing
def _rng(seed: int, family: str, *ids: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(family.encode()), *ids])


@dataclasses.dataclass(frozen=True)
class ZooSummary:
    """What `make_zoo` wrote (paths relative to `out_dir`)."""

    out_dir: str
    clips: tuple[dict, ...]
    families: tuple[str, ...]

    @property
    def num_clips(self) -> int:
        return len(self.clips)

    @property
    def num_frames(self) -> int:
        return sum(c["frames"] for c in self.clips)


def make_zoo(out_dir, families: Sequence[str] | None = None, clips_per_family: int = 8, frames: int = 90,
             seed: int = 0, skeletons_per_family: int = 2, progress: bool = False,
             name_styles: Sequence[str] | None = None) -> ZooSummary:
    """Writes the zoo as `<out>/<family>_<k>/<motion>_<i>.bvh` + `<out>/captions.json`.

    Args:
      out_dir: output folder (created).
      families: subset of `FAMILIES` (default all).
      clips_per_family: clips per family, spread round-robin over the skeleton variants; the
        motions cycle through the family's list so every motion appears once enough clips exist.
      frames: frames per clip (30 fps).
      seed: the only source of randomness; the same seed gives byte-identical files.
      skeletons_per_family: number of skeleton variants `<family>_<k>` (proportions, chain lengths).
      progress: show a tqdm progress bar.
      name_styles: naming styles drawn per skeleton variant (`NAME_STYLES`); None keeps the
        builder's names.
    Returns:
      a `ZooSummary`.
    """
    families = tuple(families) if families else FAMILIES
    for f in families:
        if f not in FAMILY_BUILDERS:
            raise ZooError(f"unknown zoo family {f!r}; choose from {', '.join(FAMILIES)}")
    if clips_per_family < 1 or skeletons_per_family < 1:
        raise ZooError("clips_per_family and skeletons_per_family must be at least 1")
    for style in name_styles or ():
        if style not in NAME_STYLES:
            raise ZooError(f"unknown naming style {style!r}; choose from {', '.join(NAME_STYLES)}")
    from unimate_jax.io.bvh import save_bvh

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for family in families:
        n_var = min(skeletons_per_family, clips_per_family)
        motions = FAMILY_MOTIONS[family]
        for i in range(clips_per_family):
            # Every motion once before any repeats; repeats move to the next skeleton variant.
            m = len(motions)
            jobs.append((family, (i + i // m) % n_var, i, motions[i % m]))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc="zoo", unit="clip")
    rigs: dict[tuple[str, int], Rig] = {}
    captions, rows = {}, []
    for family, k, i, motion in jobs:
        if (family, k) not in rigs:
            rigs[(family, k)] = make_rig(family, _rng(seed, family, k), name_styles)
        clip = make_clip(rigs[(family, k)], motion, _rng(seed, family, k, i + 1), frames)
        rel = f"{family}_{k}/{motion}_{i}.bvh"
        save_bvh(out / rel, clip.animation)  # atomic: temp file + os.replace
        captions[rel] = list(clip.captions)
        rows.append({"path": rel, "family": family, "skeleton": f"{family}_{k}", "motion": motion,
                     "style": rigs[(family, k)].style,
                     "frames": frames, "joints": clip.animation.num_joints, "captions": list(clip.captions)})
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    atomic_write_json(out / "captions.json", captions)
    return ZooSummary(str(out), tuple(rows), families)


def main(argv: list[str] | None = None) -> int:
    """`unimate zoo --out DIR [--families ...] [--clips-per-family N] [--skeletons-per-family N]
    [--frames T] [--seed S] [--name-styles ...]`; an --out that is a file, or lies under one, is
    an OSError the CLI prints as one line."""
    parser = argparse.ArgumentParser(prog="unimate zoo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--families", nargs="+", choices=FAMILIES, default=None,
                        help="families to generate (default: all)")
    parser.add_argument("--clips-per-family", type=int, default=8)
    parser.add_argument("--skeletons-per-family", type=int, default=2)
    parser.add_argument("--frames", type=int, default=90, help="frames per clip at 30 fps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name-styles", nargs="+", choices=NAME_STYLES, default=None,
                        help="joint-naming styles drawn per skeleton (default: the builder's names)")
    args = parser.parse_args(argv)
    summary = make_zoo(args.out, args.families, args.clips_per_family, args.frames, args.seed,
                       args.skeletons_per_family, progress=True, name_styles=args.name_styles)
    print(f"wrote {summary.num_clips} clips ({summary.num_frames} frames) of "
          f"{len(summary.families)} families to {summary.out_dir}")
    return 0
