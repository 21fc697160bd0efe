"""Zoo rigs: a skeleton with the joint groups (limbs) its scripted motions drive, and the builder.

World frame of every rig: y up, the character faces +z, its left side is +x (so the facing rule
`proj_xz(e_y x (right - left))` gives +z); the rest pose stands on the floor (y = 0).
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.skeleton import Skeleton

LEFT, RIGHT, CENTRE = 1, -1, 0


class ZooError(UnimateError, ValueError):
    """Unknown family, motion or naming style, or bad zoo arguments."""


@dataclasses.dataclass(frozen=True)
class Chain:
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
        return unit(np.cross(self.direction, (0.0, 0.0, 1.0)), (-1.0, 0.0, 0.0))

    @property
    def lift_axis(self) -> np.ndarray:
        """Axis whose positive rotation raises the chain tip (+y): d x y."""
        return unit(np.cross(self.direction, (0.0, 1.0, 0.0)), (0.0, 0.0, 1.0))

    @property
    def upright(self) -> bool:
        """True for legs that hang down (biped/quadruped), False for sprawled (insect) legs."""
        return self.direction[1] < -0.8


@dataclasses.dataclass(frozen=True)
class ZooRig:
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

    def group(self, name: str) -> tuple[Chain, ...]:
        return self.groups.get(name, ())


def unit(v, fallback) -> np.ndarray:
    """v / |v|, or `fallback` for a (near) zero vector."""
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.asarray(fallback, np.float64)


class RigBuilder:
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

    def build(self, family: str, facing: str, size: float) -> ZooRig:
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
                d = unit(tip - rest[idx[0]], (0.0, -1.0, 0.0))
                out.append(Chain(idx, side, phase, tuple(float(v) for v in d)))
            groups[group] = tuple(out)
        return ZooRig(family, skel, groups, facing, float(rest[0, 1]), float(size))
