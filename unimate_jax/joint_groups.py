"""Named joint groups (upper body, left arm, tail, wings, ...) from the standardised joint names.

Used by motion editing (`unimate edit --joints upper_body`): the same group name selects the
same part on a Mixamo human, a Truebones bird or a zoo quadruped, because the rules read the
standardised labels of `unimate_jax.names` and the tree, never a rig's raw spelling.

How a rig is split:
  1. every joint gets a category from its standardised label (side words dropped, the label's
     vocabulary term via `names.name_index`): core (Hips, Pelvis, Spine, Chest, Body, ...), head
     (Neck, Head, Jaw, Eye, ...), arm (Shoulder, Upper Arm, Forearm, Hand, Finger, Pincer, ...),
     leg (Thigh, Shin, Foot, Toe, Paw, Hoof, Front/Hind Leg, ...), tail, wing (Wing, Feather),
     fin, or other (Bone, Twist, unnamed joints);
  2. the torso is the root plus the core joints reachable from it through core joints (an
     unnamed joint counts as torso when core joints hang below it);
  3. every joint hanging off the torso starts a limb: that joint and its whole subtree. A
     limb's category is its first joint's (the first named one below it for unnamed joints),
     its side the first Left/Right label in it.

Groups (each a union of whole limbs, so a group always holds the joints below its joints):
  head          head limbs (neck, head, jaw, eyes, ears, ...)
  tail          tail limbs
  arms, left_arm, right_arm
                arm limbs (a Mixamo or 3ds Max Biped quadruped's front legs are named arms:
                they are its arms here too, and also in `legs`)
  wings         wing limbs (Wing/Feather names); on a rig without any, the arm limbs that hold
                no hand (no Hand/Palm/Wrist/Forearm/Elbow/named finger/pincer/claw), as on Truebones birds
                whose wing bones are called Finger
  legs, left_leg, right_leg
                leg limbs, plus arm limbs (not wings) that hang from high up to the floor in the
                rest pose (first joint >= 25 % of the rest height above the floor, lowest joint
                within 15 %): front legs named as arms
  fins          fin limbs
  lower_body    the leg limbs by name and every joint between them and the root (root,
                pelvis, the spine joints the legs hang from)
  upper_body    every joint that is neither lower body nor tail: on a Mixamo human the spine
                and everything above it; on a Truebones chicken the upper spine, wings, neck
                and head
A group the rig lacks (no legs on a snake, no wings on a human) is a `JointGroupError`.

Explicit selections: a comma-separated list of group names and raw joint names (exact, else
case-insensitive); `NAME+` selects a joint and all its descendants.
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from unimate_jax import motion
from unimate_jax import names as names_lib
from unimate_jax.errors import UnimateError

GROUPS = ("upper_body", "lower_body", "head", "tail", "wings", "arms", "left_arm", "right_arm",
          "legs", "left_leg", "right_leg", "fins")

_CATEGORY_TERMS = {
    "core": ("Pelvis", "Hips", "Spine", "Ribcage", "Body", "Upper Body", "Lower Body", "Chest",
             "Abdomen", "Waist", "Belly", "Root", "Center"),
    "head": ("Neck", "Head", "Skull", "Skull Base", "Head End", "Jaw", "Upper Jaw", "Lower Jaw",
             "Tongue", "Ear", "Eye", "Eyeball", "Eyebrow", "Eyelid", "Mouth", "Lip", "Upper Lip",
             "Lower Lip", "Nose", "Muzzle", "Chin", "Cheek", "Antenna", "Barbel", "Whisker",
             "Horn", "Crest", "Fang", "Mandible", "Large Mandible", "Lower Mandible",
             "Neck Muscle", "Gill", "Mane"),
    "arm": ("Collar", "Shoulder", "Scapula", "Arm", "Upper Arm", "Forearm", "Elbow", "Wrist",
            "Hand", "Palm", "Finger", "Thumb Finger", "Index Finger", "Middle Finger",
            "Ring Finger", "Pinky Finger", "Hand Claw", "Upper Arm Twist", "Forearm Twist",
            "Pincer"),
    "leg": ("Hip", "Thigh", "Shin", "Leg", "Knee", "Ankle", "Foot", "Heel", "Toe", "Paw", "Hoof",
            "Fetlock", "Cannon", "Metacarpus", "Phalanges", "Pastern", "Front Leg", "Middle Leg",
            "Hind Leg", "Front Paw", "Back Paw", "Front Hoof", "Rear Hoof", "Front Shoulder",
            "Back Hip", "Thigh Twist", "Shin Twist", "Thigh Muscle"),
    "tail": ("Tail", "Tail Twist", "Stinger"),
    "wing": ("Wing", "Feather"),
    "fin": ("Fin", "Pectoral Fin", "Pelvic Fin", "Dorsal Fin", "Caudal Fin", "Anal Fin"),
}
_CATEGORY = {term: cat for cat, terms in _CATEGORY_TERMS.items() for term in terms}
# Arm limbs holding one of these are arms with hands (or pincers), never wings.
_HAND_TERMS = frozenset({"Hand", "Palm", "Wrist", "Forearm", "Elbow", "Thumb Finger",
                         "Index Finger", "Middle Finger", "Ring Finger", "Pinky Finger",
                         "Pincer", "Hand Claw", "Claw"})
# An arm limb is a leg when it hangs from high up (first joint >= 25 % of the rest height above
# the floor) down to the floor (lowest joint within 15 %): a quadruped's arm-named front legs.
_FLOOR_FRACTION, _HANG_FRACTION = 0.15, 0.25


class JointGroupError(UnimateError, ValueError):
    """A joint group the rig does not have, an unknown joint name, an empty selection."""


@dataclasses.dataclass(frozen=True)
class Limb:
    """A subtree hanging off the torso.

    Attributes:
      joints: BFS indices, the limb's first joint first.
      category: "head", "arm", "leg", "tail", "wing", "fin" or "other".
      side: "Left", "Right" or None.
    """

    joints: tuple[int, ...]
    category: str
    side: str | None


def _term(label: str) -> str:
    return names_lib.VOCABULARY[names_lib.name_index(label)]


def _category(label: str) -> str:
    return _CATEGORY.get(_term(label), "other")


def _side(label: str) -> str | None:
    first = label.split(" ", 1)[0]
    return first if first in ("Left", "Right") else None


def _subtrees(parents: np.ndarray) -> list[list[int]]:
    """Descendants (BFS order, self first) of every joint of a BFS-ordered tree."""
    j = len(parents)
    children = [[] for _ in range(j)]
    for c in range(1, j):
        children[int(parents[c])].append(c)
    out = [[] for _ in range(j)]
    for r in range(j - 1, -1, -1):
        out[r] = [r] + sorted(k for c in children[r] for k in out[c])
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class RigParts:
    """A rig split into torso and limbs (see the module docstring), with its groups.

    Attributes:
      names: raw joint names.
      standard_names: standardised labels.
      parents: (J,) BFS parents.
      torso: BFS indices of the torso joints.
      limbs: the `Limb`s.
      groups: group name -> sorted joint indices (only the groups this rig has).
    """

    names: tuple[str, ...]
    standard_names: tuple[str, ...]
    parents: np.ndarray
    torso: tuple[int, ...]
    limbs: tuple[Limb, ...]
    groups: dict

    @property
    def num_joints(self) -> int:
        return len(self.names)


def rig_parts(skeleton, standard_names: Sequence[str] | None = None, up_axis: str = "y") -> RigParts:
    """Splits a `Skeleton` (source frame; `up_axis` "y" or "z") into torso, limbs and groups."""
    std = tuple(standard_names) if standard_names is not None else tuple(names_lib.standardize(skeleton.names))
    if len(std) != skeleton.num_joints:
        raise JointGroupError(f"{len(std)} standardised names for {skeleton.num_joints} joints")
    parents = np.asarray(skeleton.parents)
    j = skeleton.num_joints
    cats = [_category(s) for s in std]
    sub = _subtrees(parents)
    has_core_below = [any(cats[k] == "core" for k in sub[r][1:]) for r in range(j)]
    torso = [0]
    limb_roots = []
    in_torso = np.zeros(j, bool)
    in_torso[0] = True
    for c in range(1, j):
        if not in_torso[parents[c]]:
            continue
        if cats[c] == "core" or (cats[c] == "other" and has_core_below[c]):
            in_torso[c] = True
            torso.append(c)
        else:
            limb_roots.append(c)
    limbs = []
    for r in limb_roots:
        joints = tuple(sub[r])
        cat = next((cats[k] for k in joints if cats[k] != "other"), "other")
        side = next((s for s in (_side(std[k]) for k in joints) if s), None)
        limbs.append(Limb(joints, cat, side))

    # Rest heights in the canonical (y-up) frame, for the floor rule of `legs`.
    rest_y = motion.canonical_skeleton(skeleton, up_axis)[0].rest_positions[:, 1]
    floor, height = float(rest_y.min()), float(np.ptp(rest_y))

    def handless(limb):
        return not any(_term(std[k]) in _HAND_TERMS for k in limb.joints)

    def hangs_to_floor(limb):
        ys = rest_y[list(limb.joints)]
        return (float(ys.min()) <= floor + _FLOOR_FRACTION * height
                and float(ys[0]) >= floor + _HANG_FRACTION * height)

    arms = [l for l in limbs if l.category == "arm"]
    wings = [l for l in limbs if l.category == "wing"] or [l for l in arms if handless(l)]
    wing_set = {l.joints for l in wings}
    named_legs = [l for l in limbs if l.category == "leg"]
    legs = named_legs + [l for l in arms if l.joints not in wing_set and hangs_to_floor(l)]
    groups: dict[str, list[int]] = {
        "head": [k for l in limbs if l.category == "head" for k in l.joints],
        "tail": [k for l in limbs if l.category == "tail" for k in l.joints],
        "wings": [k for l in wings for k in l.joints],
        "arms": [k for l in arms for k in l.joints],
        "left_arm": [k for l in arms if l.side == "Left" for k in l.joints],
        "right_arm": [k for l in arms if l.side == "Right" for k in l.joints],
        "legs": [k for l in legs for k in l.joints],
        "left_leg": [k for l in legs if l.side == "Left" for k in l.joints],
        "right_leg": [k for l in legs if l.side == "Right" for k in l.joints],
        "fins": [k for l in limbs if l.category == "fin" for k in l.joints],
    }
    if named_legs:
        lower = {k for l in named_legs for k in l.joints}
        for l in named_legs:  # the chain from the root down to where each leg hangs
            p = int(parents[l.joints[0]])
            while True:
                lower.add(p)
                if p == 0:
                    break
                p = int(parents[p])
        tail = set(groups["tail"])
        upper = [k for k in range(j) if k not in lower and k not in tail]
        groups["lower_body"] = sorted(lower)
        groups["upper_body"] = upper
    groups = {g: sorted(set(groups[g])) for g in GROUPS if groups.get(g)}
    return RigParts(tuple(skeleton.names), std, parents, tuple(torso), tuple(limbs), groups)


def _describe(parts: RigParts) -> str:
    have = [f"{g} ({len(v)})" for g, v in parts.groups.items()]
    return "groups on this rig: " + (", ".join(have) if have else "none (no named limbs)")


def group_joints(skeleton, group: str, standard_names=None, up_axis: str = "y") -> tuple[int, ...]:
    """Sorted BFS indices of `group` (one of `GROUPS`) on a rig; JointGroupError if it has none."""
    parts = rig_parts(skeleton, standard_names, up_axis)
    if group not in GROUPS:
        raise JointGroupError(f"unknown joint group {group!r}; choose from {', '.join(GROUPS)}")
    if group not in parts.groups:
        raise JointGroupError(f"the rig has no {group!r} joints; {_describe(parts)}")
    return tuple(parts.groups[group])


def resolve_joints(skeleton, spec, standard_names=None, up_axis: str = "y") -> tuple[int, ...]:
    """Sorted BFS indices selected by `spec`: a string "upper_body" / "head,tail" /
    "mixamorig:LeftArm+,mixamorig:Neck" or a sequence of such items (module docstring)."""
    items = spec.split(",") if isinstance(spec, str) else [str(s) for s in spec]
    items = [s.strip() for s in items if s and s.strip()]
    if not items:
        raise JointGroupError("no joints selected: give a group (e.g. upper_body) or joint names")
    parts = rig_parts(skeleton, standard_names, up_axis)
    raw = list(parts.names)
    lower = {}
    for i, n in enumerate(raw):
        lower.setdefault(n.lower(), []).append(i)
    sub = None
    chosen: set[int] = set()
    for item in items:
        if item in GROUPS:
            if item not in parts.groups:
                raise JointGroupError(f"the rig has no {item!r} joints; {_describe(parts)}")
            chosen.update(parts.groups[item])
            continue
        name, subtree = (item[:-1], True) if item.endswith("+") and item not in raw else (item, False)
        if name in raw:
            hits = [raw.index(name)]
        else:
            hits = lower.get(name.lower(), [])
        if len(hits) != 1:
            what = "several joints are" if hits else "no joint is"
            shown = ", ".join(repr(n) for n in raw[:6]) + (", ..." if len(raw) > 6 else "")
            raise JointGroupError(f"{what} named {name!r} (joints: {shown}); {_describe(parts)}")
        if subtree:
            sub = sub or _subtrees(parts.parents)
            chosen.update(sub[hits[0]])
        else:
            chosen.add(hits[0])
    return tuple(sorted(chosen))


def joint_mask(skeleton, spec, standard_names=None, up_axis: str = "y") -> np.ndarray:
    """(J,) bool mask of `resolve_joints(skeleton, spec)`."""
    mask = np.zeros(skeleton.num_joints, bool)
    mask[list(resolve_joints(skeleton, spec, standard_names, up_axis))] = True
    return mask
