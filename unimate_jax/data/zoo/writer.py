"""Writes the procedural zoo as BVH clips + a captions.json (`make_zoo`, `unimate zoo`).

Layout written by `make_zoo(out)`:
    out/<family>_<k>/<motion>_<i>.bvh
    out/captions.json   {"<family>_<k>/<motion>_<i>.bvh": ["caption", ...], ...}

Everything is deterministic given the seed: each (family, variant, clip) draws from its own
`numpy.random.default_rng([seed, crc32(family), variant, clip])`, so the same seed writes
byte-identical files whatever subset of families is requested.
"""
from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm import tqdm

from unimate_jax.data.zoo.clips import make_clip
from unimate_jax.data.zoo.families import FAMILIES, FAMILY_BUILDERS, make_rig
from unimate_jax.data.zoo.motions import FAMILY_MOTIONS
from unimate_jax.data.zoo.naming import NAME_STYLES
from unimate_jax.data.zoo.rigs import ZooRig, ZooError
from unimate_jax.fileio import atomic_write_json
from unimate_jax.io.bvh import save_bvh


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
        bar = tqdm(total=len(jobs), desc="zoo", unit="clip")
    rigs: dict[tuple[str, int], ZooRig] = {}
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
