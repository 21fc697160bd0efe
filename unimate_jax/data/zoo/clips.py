"""One captioned zoo clip: a motion script run on a rig, with its caption paraphrases."""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from unimate_jax.animation import Animation
from unimate_jax.data.zoo.captions import TEMPLATES, paraphrases
from unimate_jax.data.zoo.motions import FAMILY_MOTIONS, SCRIPTS
from unimate_jax.data.zoo.pose import Pose
from unimate_jax.data.zoo.rigs import ZooRig, ZooError


@dataclasses.dataclass(frozen=True)
class MotionSpec:
    """A scripted motion: the function that writes it and caption paraphrases ({s} = subject)."""

    fn: Callable
    captions: Callable[[dict], tuple[str, ...]]


MOTIONS: dict[str, MotionSpec] = {name: MotionSpec(fn, TEMPLATES[name]) for name, fn in SCRIPTS.items()}


@dataclasses.dataclass(frozen=True)
class ZooClip:
    """One generated clip: the animation and its caption paraphrases."""

    family: str
    motion: str
    animation: Animation
    captions: tuple[str, ...]
    info: dict


def make_clip(rig: ZooRig, motion: str, rng: np.random.Generator, frames: int = 90) -> ZooClip:
    """Scripts `motion` on `rig` with speed/amplitude/phase drawn from `rng`."""
    if motion not in MOTIONS:
        raise ZooError(f"unknown zoo motion {motion!r}; choose from {', '.join(MOTIONS)}")
    if motion not in FAMILY_MOTIONS[rig.family]:
        raise ZooError(f"motion {motion!r} does not apply to family {rig.family!r} "
                       f"(expected one of {', '.join(FAMILY_MOTIONS[rig.family])})")
    if frames < 2:
        raise ZooError(f"frames must be at least 2, got {frames}")
    spec = MOTIONS[motion]
    pose = Pose(rig, frames)
    info = spec.fn(pose, rng, {"speed": float(rng.uniform(0.8, 1.25))}) or {}
    captions = paraphrases(rig.family, spec.captions(info), rng)
    return ZooClip(rig.family, motion, pose.animation(motion), captions, info)
