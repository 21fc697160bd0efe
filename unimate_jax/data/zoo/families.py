"""The ten skeleton families of the zoo: parameterised builders with standard joint names.

Each builder draws proportions and chain lengths from its `rng` and names joints in one of the
builder's side-marked forms (`LeftX`, `Bip01_L_X`, `L_X`, `X_L`: `naming.split_side` reads them),
in the Mixamo / 3ds Max Biped / Truebones conventions of real assets; `make_rig` may re-spell them
in a naming style.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from unimate_jax.data.zoo.naming import restyle
from unimate_jax.data.zoo.rigs import LEFT, RIGHT, ZooRig, RigBuilder, ZooError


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


def _biped(rng) -> ZooRig:
    b = RigBuilder()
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


def _quadruped(rng) -> ZooRig:
    b = RigBuilder()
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
        # Front legs named as legs (Rigify / Unreal animal rigs); the humanoid-derived styles
        # spell them as arms (`ARM_NAMED_FRONT_LEGS`).
        front = b.chain([_side_name("bip", side, p) for p in ("FrontThigh", "FrontCalf", "FrontFoot", "FrontToe0")],
                        spine[-1], [(side * w, -0.05 * leg, 0), (0, -thigh, 0.03 * leg), (0, -shin, -0.02 * leg),
                                    (0, -foot + 0.03 * leg, 0.08 * leg)], end=(0, 0, 0.08 * leg))
        # Trot: diagonal pairs in phase.
        b.limb("legs", hind, side, 0.0 if side == LEFT else 0.5)
        b.limb("legs", front, side, 0.5 if side == LEFT else 0.0)
    return b.build("quadruped", "lateral", leg)


def _sprawled_legs(b: RigBuilder, rng, body: int, names: Callable[[int, int, int], str], n_per_side: int,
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


def _hexapod(rng) -> ZooRig:
    b = RigBuilder()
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


def _spider(rng) -> ZooRig:
    b = RigBuilder()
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


def _crab(rng) -> ZooRig:
    b = RigBuilder()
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


def _snake(rng) -> ZooRig:
    b = RigBuilder()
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


def _fish(rng) -> ZooRig:
    b = RigBuilder()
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


def _bird(rng) -> ZooRig:
    b = RigBuilder()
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


def _robot_arm(rng) -> ZooRig:
    b = RigBuilder()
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


def _desk_lamp(rng) -> ZooRig:
    b = RigBuilder()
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


def make_rig(family: str, rng: np.random.Generator, styles: Sequence[str] | None = None) -> ZooRig:
    """A random skeleton of `family` (proportions and chain lengths drawn from `rng`).

    styles: naming styles to draw from (None: keep the builder's names, as the zoo always did).
    """
    if family not in FAMILY_BUILDERS:
        raise ZooError(f"unknown zoo family {family!r}; choose from {', '.join(FAMILIES)}")
    rig = FAMILY_BUILDERS[family](rng)
    if styles:
        rig = restyle(rig, str(styles[int(rng.integers(len(styles)))]))
    return rig
