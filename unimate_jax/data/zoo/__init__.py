"""The procedural skeleton zoo: parameterised skeleton families and scripted, captioned motions.

The real corpora (Truebones, Mixamo, Objaverse-XL) are not reachable offline, so the zoo is the
CPU-scale stand-in: ten skeleton families with standard (Mixamo / 3ds Max Biped / Truebones style)
joint names and fifteen scripted motions, written out as BVH through the real `save_bvh` plus a
`captions.json` in the caption-file format of `unimate_jax.data.captions`, so that training data
goes through the same import and curation path as real data.

Modules, one concept each:
  rigs      `ZooRig` / `Chain` (a skeleton and the joint groups motions drive), the rig builder
  families  the ten family builders, `FAMILIES`, `make_rig`
  naming    naming styles (`NAME_STYLES`, `restyle`)
  pose      the pose track a script writes (`Pose`, `FPS`), easing curves
  gait      stepping with planted feet (walks, runs, turns)
  motions   the motion scripts and `FAMILY_MOTIONS`
  captions  caption templates and subject words
  clips     `MOTIONS`, `make_clip` (a captioned clip)
  writer    `make_zoo` (BVH + captions.json; `unimate zoo` is `cli.zoo`)
"""
from unimate_jax.data.zoo.captions import SUBJECTS, TEMPLATES
from unimate_jax.data.zoo.clips import MOTIONS, MotionSpec, ZooClip, make_clip
from unimate_jax.data.zoo.families import FAMILIES, FAMILY_BUILDERS, make_rig
from unimate_jax.data.zoo.motions import FAMILY_MOTIONS
from unimate_jax.data.zoo.naming import (ARM_FRONT_LEG_STYLES, ARM_NAMED_FRONT_LEGS, NAME_STYLES, restyle,
                                         split_side, style_name)
from unimate_jax.data.zoo.pose import FPS
from unimate_jax.data.zoo.rigs import CENTRE, LEFT, RIGHT, Chain, ZooRig, ZooError
from unimate_jax.data.zoo.writer import ZooSummary, make_zoo

__all__ = [
    "ARM_FRONT_LEG_STYLES", "ARM_NAMED_FRONT_LEGS", "CENTRE", "FAMILIES", "FAMILY_BUILDERS", "FAMILY_MOTIONS",
    "FPS", "LEFT", "MOTIONS", "NAME_STYLES", "RIGHT", "SUBJECTS", "TEMPLATES", "Chain", "MotionSpec",
    "ZooClip", "ZooError", "ZooRig", "ZooSummary", "make_clip", "make_rig", "make_zoo", "restyle", "split_side",
    "style_name",
]
