"""Evaluation splits: the rigs and prompts a model is evaluated on (step 1 of the protocol).

A split config (`unimate_jax.eval.configs`, by name, or any file with the same fields) names
rigs and prompts. `zoo_heldout` draws rigs of held-out families and naming styles from the
procedural zoo and writes them as BVH into `OUT/rigs/`; `truebones` reads the paper's seven
held-out characters from the user's Truebones folder.
"""
from __future__ import annotations

import dataclasses
import importlib
import pkgutil
from pathlib import Path

import numpy as np

from unimate_jax.animation import Animation
from unimate_jax.config_loading import load_config
from unimate_jax.data import zoo
from unimate_jax.errors import ConfigError, UnimateError
from unimate_jax.eval import configs as split_configs
from unimate_jax.io import save_bvh

KINDS = ("zoo", "truebones")
FPS = 30.0


class ProtocolError(UnimateError, ValueError):
    """A split that cannot be evaluated: unknown config, missing data, a foreign output folder."""


def split_names() -> list[str]:
    """The splits shipped in the package (`unimate_jax.eval.configs`), by module name."""
    return sorted(m.name for m in pkgutil.iter_modules(split_configs.__path__) if not m.name.startswith("_"))


def load_split_config(spec: str, data_dir=None):
    """A split config from a packaged split's name ("zoo_heldout[:variant]") or a config file.

    data_dir: the Truebones folder (overrides the config's `data_dir`).
    """
    path, _, variant = str(spec).partition(":")
    file = Path(path)
    if file.suffix != ".py" and "/" not in path:
        if path not in split_names():
            raise ProtocolError(f"unknown split {path!r}: not a config file, and not one of "
                                f"{', '.join(split_names()) or '(none found)'}")
        module = importlib.import_module(f"{split_configs.__name__}.{path}")
        try:
            config = module.get_config(variant)
        except UnimateError:
            raise
        except Exception as e:  # a bad variant value is a user error: one line naming the spec
            raise ConfigError(f"config {spec}: {type(e).__name__}: {e}") from e
        where = path
    else:
        if not file.is_file():
            raise ProtocolError(f"unknown split {path!r}: not a config file, and not one of "
                                f"{', '.join(split_names()) or '(none found)'}")
        config = load_config(str(file) + (f":{variant}" if variant else ""))
        where = str(file)
    kind = config.get("kind")
    if kind not in KINDS:
        raise ProtocolError(f"{where}: kind {kind!r} is not a split kind ({', '.join(KINDS)})")
    if data_dir is not None:
        if kind != "truebones":
            raise ProtocolError(f"--data-dir is for the truebones split; {config.name} is a {kind} split")
        config.data_dir = str(data_dir)
    return config


@dataclasses.dataclass(frozen=True)
class EvalRig:
    """One skeleton of a split and the prompts it is animated with.

    Attributes:
      name: the skeleton's key in the report ("spider_blender_0", "Crab").
      group: the report row it belongs to (zoo: its family; Truebones: its morphology).
      asset: the rig file `unimate sample` reads.
      prompts: the prompts.
      family, style: zoo family and naming style ("" for Truebones).
      held_out: why it is unseen: "family", "style" or "skeleton".
      motions: zoo: the scripted motion behind each prompt (for the reference clips).
      references: Truebones: the character's clip files (FID references).
      index: zoo: the rig's number among those of its family and style.
    """

    name: str
    group: str
    asset: str
    prompts: tuple
    family: str = ""
    style: str = ""
    held_out: str = ""
    motions: tuple = ()
    references: tuple = ()
    index: int = 0


@dataclasses.dataclass(frozen=True, eq=False)
class Split:
    name: str
    kind: str
    seed: int
    rigs: tuple
    config: object
    zoo_rigs: dict = dataclasses.field(default_factory=dict)  # name -> data.zoo.ZooRig

    @property
    def num_prompts(self) -> int:
        return sum(len(r.prompts) for r in self.rigs)


def rest_animation(skeleton) -> Animation:
    """A one-frame clip of the skeleton's rest pose at 30 FPS (the rig files the zoo split writes)."""
    q = np.zeros((1, skeleton.num_joints, 4))
    q[..., 0] = 1.0
    return Animation(skeleton, q, skeleton.offsets[:1].copy(), FPS, name="rest")


def _zoo_plan(config):
    plan = []
    for f in tuple(config.held_out_families) + tuple(config.seen_families):
        if f not in zoo.FAMILIES:
            raise ProtocolError(f"split {config.name}: unknown zoo family {f!r} ({', '.join(zoo.FAMILIES)})")
    for s in config.held_out_styles:
        if s not in zoo.NAME_STYLES:
            raise ProtocolError(f"split {config.name}: unknown naming style {s!r} ({', '.join(zoo.NAME_STYLES)})")
    for m in config.motions:
        if m not in zoo.MOTIONS:
            raise ProtocolError(f"split {config.name}: unknown zoo motion {m!r} ({', '.join(zoo.MOTIONS)})")
    for family in config.held_out_families:
        plan += [(family, style, "family") for style in config.held_out_styles]
    for family in config.seen_families:
        if family not in config.held_out_families:
            plan += [(family, style, "style") for style in config.held_out_styles]
    return plan


def zoo_rng(config, *ids) -> np.random.Generator:
    return np.random.default_rng([int(config.seed), *[int(i) for i in ids]])


@dataclasses.dataclass(frozen=True)
class ZooSplitRig:
    """One zoo rig of a split: family, naming style, why it is unseen, its index k, the rig."""

    family: str
    style: str
    held_out: str
    index: int
    rig: object  # data.zoo.ZooRig

    @property
    def name(self) -> str:
        return f"{self.family}_{self.style}_{self.index}"


def zoo_split_rigs(config) -> list[ZooSplitRig]:
    """The rigs of a zoo split config, each drawn from (seed, family, style, k): the one source
    of held-out zoo skeletons (the protocol and `eval.control_check` both read it)."""
    out = []
    for family, style, held in _zoo_plan(config):
        fi, si = zoo.FAMILIES.index(family), zoo.NAME_STYLES.index(style)
        for k in range(int(config.rigs_per_family)):
            out.append(ZooSplitRig(family, style, held, k, zoo.make_rig(family, zoo_rng(config, fi, si, k), [style])))
    return out


def _build_zoo(config, workdir: Path) -> Split:
    rigs_dir = workdir / "rigs"
    rigs_dir.mkdir(parents=True, exist_ok=True)
    rigs, zoo_rigs = [], {}
    for drawn in zoo_split_rigs(config):
        family, style, held, k, zrig = drawn.family, drawn.style, drawn.held_out, drawn.index, drawn.rig
        fi, si = zoo.FAMILIES.index(family), zoo.NAME_STYLES.index(style)
        motions = tuple(m for m in zoo.FAMILY_MOTIONS[family] if not config.motions or m in config.motions)
        if not motions:
            continue
        prompts = []
        for m in motions:  # the caption of the first scripted reference clip of the motion
            rng = zoo_rng(config, fi, si, k, list(zoo.MOTIONS).index(m), 0)
            clip = zoo.make_clip(zrig, m, rng, int(config.clip_frames))
            pick = zoo_rng(config, fi, si, k, list(zoo.MOTIONS).index(m), 0, 1)
            prompts.append(clip.captions[int(pick.integers(len(clip.captions)))])
        name = f"{family}_{style}_{k}"
        path = rigs_dir / f"{name}.bvh"
        save_bvh(path, rest_animation(zrig.skeleton))
        rigs.append(EvalRig(name, family, str(path.resolve()), tuple(prompts), family, style, held, motions,
                            index=k))
        zoo_rigs[name] = zrig
    if not rigs:
        raise ProtocolError(f"split {config.name} has no rig with any of the motions {tuple(config.motions)}")
    return Split(str(config.name), "zoo", int(config.seed), tuple(rigs), config, zoo_rigs)


def _character_clips(data: Path, name: str) -> list[Path]:
    """`<data>/<name>/**/*.bvh` (any case of the folder name), else `<data>/<name>_*.bvh`."""
    low = name.lower()
    for sub in sorted(p for p in data.iterdir() if p.is_dir()):
        if sub.name.lower() == low:
            found = sorted(p for p in sub.rglob("*") if p.suffix.lower() == ".bvh")
            if found:
                return found
    return sorted(p for p in data.iterdir() if p.is_file() and p.suffix.lower() == ".bvh"
                  and p.stem.lower().startswith(low + "_"))


def _build_truebones(config) -> Split:
    names = list(config.skeletons.keys())
    if not config.get("data_dir"):
        raise ProtocolError(f"the truebones split needs your Truebones Zoo data: pass --data-dir DIR "
                            f"(a folder with <Character>/*.bvh for {', '.join(names)}) or set "
                            "UNIMATE_TRUEBONES_DIR")
    data = Path(config.data_dir).expanduser()
    if not data.is_dir():
        raise ProtocolError(f"Truebones data folder not found: {data}")
    found = {n: _character_clips(data, n) for n in names}
    missing = [n for n, files in found.items() if not files]
    if missing:
        raise ProtocolError(f"{data} has no Truebones clips of {', '.join(missing)} (expected "
                            f"<Character>/*.bvh or <Character>_*.bvh for each held-out character)")
    rigs = []
    for n in names:
        files = found[n]
        tpose = [p for p in files if "tpose" in p.stem.lower().replace("-", "").replace("_", "")]
        asset = (tpose or files)[0]
        refs = [p for p in files if p not in tpose] or files
        entry = config.skeletons[n]
        rigs.append(EvalRig(n, str(entry.morphology), str(asset.resolve()), tuple(entry.prompts),
                            held_out="skeleton", references=tuple(str(p) for p in refs)))
    return Split(str(config.name), "truebones", int(config.seed), tuple(rigs), config)


def check_split(spec: str, data_dir=None):
    """The split config of `spec`, with its rigs' sources checked (nothing is written)."""
    config = load_split_config(spec, data_dir)
    if config.kind == "truebones":
        _build_truebones(config)
    else:
        _zoo_plan(config)
    return config


def build_split(config, workdir) -> Split:
    """The rigs and prompts of a split config (the zoo split writes its rigs into workdir/rigs)."""
    if config.kind == "zoo":
        return _build_zoo(config, Path(workdir))
    return _build_truebones(config)


@dataclasses.dataclass(frozen=True)
class EvalPair:
    """One clip to generate: rig index, prompt index, sample index, and its pairs.jsonl row."""

    rig: int
    prompt: int
    sample: int
    row: dict


def split_pairs(split: Split, samples: int, frames: int | None = None) -> list[EvalPair]:
    """Every (rig, prompt) x `samples`; sample k draws its noise from seed `split.seed + k`."""
    out = []
    for ri, rig in enumerate(split.rigs):
        for pi, prompt in enumerate(rig.prompts):
            for s in range(samples):
                out.append(EvalPair(ri, pi, s, {"asset": rig.asset, "prompt": prompt,
                                            "seed": split.seed + s, "frames": frames or None}))
    return out
