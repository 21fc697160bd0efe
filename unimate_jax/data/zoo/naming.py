"""Naming styles: the zoo's joint names re-spelled in the conventions of the real ecosystems.

A rig is built with the builder's names (side-marked as `LeftX`, `Bip01_L_X`, `L_X` or `X_L`), then
re-spelled in one style, so a model trained on the zoo meets the spellings users' rigs have; the
standardiser (`unimate_jax.names`) maps them back.
"""
from __future__ import annotations

import dataclasses
import re

from unimate_jax.data.zoo.rigs import CENTRE, LEFT, RIGHT, ZooRig, ZooError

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


# Rigs built on humanoid skeletons (3ds Max Biped, as Truebones' animals are; Mixamo; HumanIK;
# CMU-style) name a quadruped's front legs as arms, the others (Rigify, Unreal) as front legs.
ARM_NAMED_FRONT_LEGS = {"FrontThigh": "UpperArm", "FrontCalf": "Forearm", "FrontFoot": "Hand",
                        "FrontToe0": "Finger0"}
ARM_FRONT_LEG_STYLES = ("mixamo", "max_biped", "truebones", "cmu", "maya_hik")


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


def restyle(rig: ZooRig, style: str) -> ZooRig:
    """The same rig with every joint name spelled in `style` (topology and motion untouched)."""
    parts = ARM_NAMED_FRONT_LEGS if style in ARM_FRONT_LEG_STYLES else {}
    raw = []
    for i, n in enumerate(rig.skeleton.names):
        side, part = split_side(n)
        raw.append(style_name(style, side, parts.get(part, part), i))
    if len(set(raw)) != len(raw):  # never expected; a collision would make an ambiguous rig
        raise ZooError(f"naming style {style!r} gives duplicate joint names on a {rig.family} rig")
    return dataclasses.replace(rig, skeleton=dataclasses.replace(rig.skeleton, names=raw), style=style)
