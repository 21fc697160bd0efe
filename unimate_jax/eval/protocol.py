"""The evaluation protocol: generate a held-out split through `unimate sample`, then score it.

    unimate evaluate --config zoo_heldout --checkpoint CKPT [--out DIR] [--samples 5] ...

1. Split (`load_split_config`, `build_split`): a config of `configs/eval/` (or any file with
   the same fields) names rigs and prompts. `zoo_heldout` draws rigs of held-out families and
   naming styles from the procedural zoo and writes them as BVH into `OUT/rigs/`; `truebones`
   reads the paper's seven held-out characters from the user's Truebones folder.
2. Generation (`generate`): every (rig, prompt) gets `samples` clips; sample k uses seed
   `split seed + k` (the Truebones split: 10, 11, ...). The pairs go to `OUT/pairs.jsonl` and
   through `unimate sample` itself (`animate_cli.sample_main`) into `OUT/clips/`, which skips
   clips that exist, so an interrupted evaluation resumes. `OUT/manifest.json` records what
   the clips were made with, and a different setup in the same folder is refused.
3. Metrics (`score`), per skeleton, per group (a zoo family or a Truebones morphology) and
   overall, on the files `unimate sample` wrote:
   - FID: kinetic features (`eval.kinetic`) of the skeleton's generated clips against its
     reference clips (the zoo's scripted clips of the same rig and motions, cut to the generated
     length; the Truebones character's own clips), z-scored with the reference statistics
     (`fid`; `fid_raw` without the z-scoring); the group and overall values are unweighted means
     over skeletons (docs/evaluation.md);
   - diversity: mean pairwise joint distance among the samples of each prompt (canonical units:
     topology diameters), averaged over prompts;
   - Skate / Slide (`eval.foot_contact`), over the clips of rigs that have contact joints;
   - text consistency (`eval.text_consistency`): top-1 / top-3 accuracy of the zoo action judge
     against each prompt's action, and R-precision among the actions the split asks for;
     prompts without a known action are counted, not scored;
   - control figures (`eval.control`): travel, lift, articulation (means), penetration and
     bone-length error (worst), the fraction of finite clips.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from unimate_jax.errors import UnimateError

SPLITS_DIR = Path(__file__).resolve().parents[2] / "configs" / "eval"
KINDS = ("zoo", "truebones")
FPS = 30.0


class ProtocolError(UnimateError, ValueError):
    """A split that cannot be evaluated: unknown config, missing data, a foreign output folder."""


# ============================================================================ splits
def split_names() -> list[str]:
    """The splits shipped in configs/eval/ (by file stem)."""
    return sorted(p.stem for p in SPLITS_DIR.glob("*.py")) if SPLITS_DIR.is_dir() else []


def load_split_config(spec: str, data_dir=None):
    """A split config from a name in configs/eval/ ("zoo_heldout[:variant]") or a file path.

    data_dir: the Truebones folder (overrides the config's `data_dir`).
    """
    from unimate_jax.config_loading import load_config

    path, _, variant = str(spec).partition(":")
    file = Path(path)
    if file.suffix != ".py" and "/" not in path:
        file = SPLITS_DIR / f"{path}.py"
    if not file.is_file():
        raise ProtocolError(f"unknown split {path!r}: not a config file, and not one of "
                            f"{', '.join(split_names()) or '(none found)'} (configs/eval/)")
    config = load_config(str(file) + (f":{variant}" if variant else ""))
    kind = config.get("kind")
    if kind not in KINDS:
        raise ProtocolError(f"{file}: kind {kind!r} is not a split kind ({', '.join(KINDS)})")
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
    zoo_rigs: dict = dataclasses.field(default_factory=dict)  # name -> zoo.Rig

    @property
    def num_prompts(self) -> int:
        return sum(len(r.prompts) for r in self.rigs)


def _rest_animation(skeleton):
    from unimate_jax.animation import Animation

    q = np.zeros((1, skeleton.num_joints, 4))
    q[..., 0] = 1.0
    return Animation(skeleton, q, skeleton.offsets[:1].copy(), FPS, name="rest")


def _zoo_plan(config):
    from unimate_jax.data import zoo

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


def _zoo_rng(config, *ids) -> np.random.Generator:
    return np.random.default_rng([int(config.seed), *[int(i) for i in ids]])


def _build_zoo(config, workdir: Path) -> Split:
    from unimate_jax.data import zoo
    from unimate_jax.io import save_bvh

    rigs_dir = workdir / "rigs"
    rigs_dir.mkdir(parents=True, exist_ok=True)
    rigs, zoo_rigs = [], {}
    for family, style, held in _zoo_plan(config):
        fi, si = zoo.FAMILIES.index(family), zoo.NAME_STYLES.index(style)
        for k in range(int(config.rigs_per_family)):
            zrig = zoo.make_rig(family, _zoo_rng(config, fi, si, k), [style])
            motions = tuple(m for m in zoo.FAMILY_MOTIONS[family] if not config.motions or m in config.motions)
            if not motions:
                continue
            prompts = []
            for m in motions:  # the caption of the first scripted reference clip of the motion
                rng = _zoo_rng(config, fi, si, k, list(zoo.MOTIONS).index(m), 0)
                clip = zoo.make_clip(zrig, m, rng, int(config.clip_frames))
                pick = _zoo_rng(config, fi, si, k, list(zoo.MOTIONS).index(m), 0, 1)
                prompts.append(clip.captions[int(pick.integers(len(clip.captions)))])
            name = f"{family}_{style}_{k}"
            path = rigs_dir / f"{name}.bvh"
            save_bvh(path, _rest_animation(zrig.skeleton))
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


# ============================================================================ generation
@dataclasses.dataclass(frozen=True)
class Pair:
    """One clip to generate: rig index, prompt index, sample index, and its sample-pairs row."""

    rig: int
    prompt: int
    sample: int
    row: dict


def sample_pairs(split: Split, samples: int, frames: int | None = None) -> list[Pair]:
    """Every (rig, prompt) x `samples`; sample k draws its noise from seed `split.seed + k`."""
    out = []
    for ri, rig in enumerate(split.rigs):
        for pi, prompt in enumerate(rig.prompts):
            for s in range(samples):
                out.append(Pair(ri, pi, s, {"asset": rig.asset, "prompt": prompt,
                                            "seed": split.seed + s, "frames": frames or None}))
    return out


def clip_path(clips_dir: Path, index: int, asset) -> Path:
    """Where `unimate sample` writes pair `index` (its naming: `{index:05d}_{asset stem}{suffix}`)."""
    src = Path(asset)
    return Path(clips_dir) / f"{index:05d}_{src.stem}{'.bvh' if src.suffix.lower() == '.bvh' else '.glb'}"


def _checkpoint_identity(checkpoint) -> dict:
    if checkpoint is None:
        from unimate_jax.model_file import DEFAULT_MODEL

        path = Path(DEFAULT_MODEL)
    else:
        path = Path(checkpoint).expanduser().resolve()
    ident = {"path": str(path)}
    if path.is_file():
        st = path.stat()
        ident.update(size=st.st_size, mtime_ns=st.st_mtime_ns)
    elif (path / "checkpoints").is_dir():
        ident["steps"] = sorted(p.name for p in (path / "checkpoints").iterdir())
    return ident


def _manifest(split: Split, pairs: Sequence[Pair], checkpoint, steps, cfg) -> dict:
    rows = [p.row for p in pairs]
    digest = hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()[:16]
    return {"split": split.name, "kind": split.kind, "seed": split.seed, "pairs": len(rows),
            "pairs_sha256": digest, "checkpoint": _checkpoint_identity(checkpoint),
            "steps": steps, "cfg": cfg}


def check_manifest(out: Path, manifest: dict) -> None:
    """Refuses an output folder whose clips were made with another setup; writes the manifest."""
    from unimate_jax.fileio import atomic_write_json

    path = Path(out) / "manifest.json"
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError):
            old = {}
        diff = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
        if diff:
            raise ProtocolError(f"{out} holds clips of another evaluation (different {', '.join(diff)}); "
                                "pass another --out, or delete the folder to start over")
    else:
        atomic_write_json(path, manifest)


def generate(split: Split, pairs: Sequence[Pair], out, *, checkpoint=None, steps=None, cfg=None,
             batch_size: int = 16) -> list[Path]:
    """Writes OUT/pairs.jsonl and runs `unimate sample` on it into OUT/clips (existing clips are
    kept); returns the clip path of every pair. OUT/sampling.json adds up the clips sampled and
    the seconds it took over every run that wrote to OUT (`sampling_cost`)."""
    from unimate_jax.animate_cli import sample_main
    from unimate_jax.fileio import atomic_write_json, atomic_write_text

    out = Path(out)
    check_manifest(out, _manifest(split, pairs, checkpoint, steps, cfg))
    pairs_file = out / "pairs.jsonl"
    atomic_write_text(pairs_file, "".join(json.dumps(p.row) + "\n" for p in pairs))
    clips = out / "clips"
    argv = ["--pairs", str(pairs_file), "--out", str(clips), "--batch-size", str(int(batch_size))]
    if steps is not None:
        argv += ["--steps", str(int(steps))]
    if cfg is not None:
        argv += ["--cfg", repr(float(cfg))]
    if checkpoint is not None:
        argv += ["--checkpoint", str(checkpoint)]
    paths = [clip_path(clips, k, p.row["asset"]) for k, p in enumerate(pairs)]
    before = sum(p.is_file() for p in paths)
    t0 = time.perf_counter()
    sample_main(argv)
    seconds = time.perf_counter() - t0
    sampled = sum(p.is_file() for p in paths) - before
    if sampled:
        cost = sampling_cost(out) or {"clips": 0, "seconds": 0.0}
        atomic_write_json(out / "sampling.json", {"clips": cost["clips"] + sampled,
                                                  "seconds": cost["seconds"] + seconds})
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise ProtocolError(f"unimate sample did not write {len(missing)} clip(s), e.g. {missing[0]}")
    return paths


def sampling_cost(out) -> dict | None:
    """{"clips", "seconds"} that `unimate sample` spent on OUT's clips (model load and compiles
    included) over every run, or None before the first."""
    try:
        cost = json.loads((Path(out) / "sampling.json").read_text())
        return {"clips": int(cost["clips"]), "seconds": float(cost["seconds"])}
    except (OSError, ValueError, KeyError, TypeError):
        return None


# ============================================================================ per-clip analysis
@dataclasses.dataclass(frozen=True, eq=False)
class _RigContext:
    names: tuple
    standard: tuple
    facing: object
    transform: object
    has_contact: bool


def _rig_context(skeleton) -> _RigContext:
    from unimate_jax import motion, names
    from unimate_jax.eval.foot_contact import contact_joints

    std = tuple(names.standardize(skeleton.names))
    pair = names.facing_pair(std, skeleton.names)
    transform = motion.canonicalize(_rest_animation(skeleton), pair).transform
    return _RigContext(tuple(skeleton.names), std, pair, transform,
                       bool(contact_joints(std, skeleton.parents)))


@dataclasses.dataclass(frozen=True, eq=False)
class ClipRecord:
    """What the metrics need from one clip (positions in the rig's canonical rest frame)."""

    rig: str
    prompt: str
    prompt_index: int
    sample: int
    positions: np.ndarray
    kinetic: np.ndarray
    text_features: np.ndarray
    foot: object  # FootContactMetrics or None (no contact joints)
    control: dict


def analyse_clip(animation, ctx: _RigContext, rig: str, prompt: str, prompt_index: int = 0,
                 sample: int = 0) -> ClipRecord:
    """Positions, kinetic features, judge features, foot contact and control figures of a clip."""
    from unimate_jax import kinematics, motion
    from unimate_jax.eval import text_consistency as tc
    from unimate_jax.eval.control import control_figures
    from unimate_jax.eval.foot_contact import animation_foot_contact
    from unimate_jax.eval.kinetic import kinetic_features

    anim = animation if abs(animation.fps - FPS) < 1e-6 else motion.resample(animation, FPS)
    pos = ctx.transform.apply(kinematics.world_positions(anim))
    foot = animation_foot_contact(anim, ctx.standard) if ctx.has_contact else None
    return ClipRecord(rig, prompt, prompt_index, sample, pos, kinetic_features(pos, FPS),
                      tc.clip_features(tc.canonical_positions(anim, ctx.facing), FPS), foot,
                      control_figures(anim).as_dict())


def _zoo_references(split: Split, rig: EvalRig, frames: int, ctx: _RigContext) -> list[ClipRecord]:
    """`reference_clips` scripted clips per motion of the rig, cut to `frames` like a training crop."""
    from unimate_jax.animation import Animation
    from unimate_jax.data import zoo

    config = split.config
    zrig = split.zoo_rigs[rig.name]
    fi, si = zoo.FAMILIES.index(rig.family), zoo.NAME_STYLES.index(rig.style)
    out = []
    for m in rig.motions:
        for i in range(int(config.reference_clips)):
            rng = _zoo_rng(config, fi, si, rig.index, list(zoo.MOTIONS).index(m), i)
            clip = zoo.make_clip(zrig, m, rng, max(int(config.clip_frames), frames))
            a = clip.animation
            start = int(rng.integers(0, a.num_frames - frames + 1))
            window = Animation(a.skeleton, a.rotations[start:start + frames],
                               a.root_positions[start:start + frames], a.fps, None, m)
            out.append(analyse_clip(window, ctx, rig.name, clip.captions[0], rig.motions.index(m), i))
    return out


def _truebones_references(rig: EvalRig, ctx: _RigContext) -> tuple[list[ClipRecord], list[str]]:
    from unimate_jax import io

    out, skipped = [], []
    for path in rig.references:
        anim = io.load_bvh(path)
        if tuple(anim.skeleton.names) != ctx.names:
            skipped.append(f"{path} (joints differ from the rig {Path(rig.asset).name})")
            continue
        if anim.num_frames < 4:
            skipped.append(f"{path} ({anim.num_frames} frames)")
            continue
        out.append(analyse_clip(anim, ctx, rig.name, ""))
    return out, skipped


# ============================================================================ aggregation
def _nanmean(values) -> float:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def _control_summary(records: Sequence[ClipRecord]) -> dict:
    c = [r.control for r in records]
    fin = [x for x in c if x["finite"]]
    if not fin:
        nan = float("nan")
        return dict(travel=nan, lift=nan, articulation=nan, jitter=nan, penetration=nan,
                    bone_error=nan, finite=0.0 if c else nan)
    mean = {k: _nanmean(x[k] for x in fin) for k in ("travel", "lift", "articulation", "jitter")}
    return dict(**mean, penetration=float(max(x["penetration"] for x in fin)),
                bone_error=float(max(x["bone_error"] for x in fin)), finite=len(fin) / len(c))


def _metrics(records: Sequence[ClipRecord], fids: Sequence[float], raw_fids: Sequence[float],
             diversities: Sequence[float], classifier, candidates, skeletons: int) -> dict:
    from unimate_jax.eval import text_consistency as tc
    from unimate_jax.eval.foot_contact import mean_foot_contact

    feet = [r.foot for r in records if r.foot is not None]
    foot = mean_foot_contact(feet) if feet else None
    out = {"skeletons": skeletons, "clips": len(records),
           "fid": _nanmean(fids), "fid_raw": _nanmean(raw_fids), "diversity": _nanmean(diversities),
           "skate": foot.skate if foot else float("nan"), "slide": foot.slide if foot else float("nan"),
           "foot_clips": len(feet)}
    if records:
        text = tc.score_prompts(classifier, np.stack([r.text_features for r in records]),
                                   [r.prompt for r in records], candidates)
        out.update(text_top1=text["top1"], text_top3=text["top3"], r_precision_1=text["r_precision_1"],
                   r_precision_3=text["r_precision_3"], text_clips=text["clips"], text_unmapped=text["unmapped"])
    out.update(_control_summary(records))
    return out


def _by_action(records: Sequence[ClipRecord], classifier) -> dict:
    from unimate_jax.eval import text_consistency as tc

    groups: dict = {}
    for r in records:
        groups.setdefault(tc.prompt_action(r.prompt) or "(none)", []).append(r)
    out = {}
    for action, rs in sorted(groups.items()):
        pred = classifier.predict(np.stack([r.text_features for r in rs]))
        c = _control_summary(rs)
        out[action] = {"clips": len(rs), "travel": c["travel"], "lift": c["lift"],
                       "articulation": c["articulation"], "jitter": c["jitter"],
                       "judged": {a: pred.count(a) for a in sorted(set(pred))}}
    return out


def score(split: Split, pairs: Sequence[Pair], paths: Sequence[Path], classifier) -> dict:
    """The report of generated clips (`generate`'s paths): per skeleton, group and overall."""
    from unimate_jax import io
    from unimate_jax.eval import text_consistency as tc
    from unimate_jax.eval.diversity import diversity
    from unimate_jax.eval.fid import FidError, fid

    records: dict[str, list[ClipRecord]] = {r.name: [] for r in split.rigs}
    contexts: dict[str, _RigContext] = {}
    for pair, path in zip(pairs, paths):
        rig = split.rigs[pair.rig]
        anim = io.load_bvh(path) if path.suffix.lower() == ".bvh" else io.load(path).animations[-1]
        if rig.name not in contexts:
            contexts[rig.name] = _rig_context(anim.skeleton)
        records[rig.name].append(analyse_clip(anim, contexts[rig.name], rig.name, rig.prompts[pair.prompt],
                                              pair.prompt, pair.sample))
    frames = {r.positions.shape[0] for rs in records.values() for r in rs}
    if len(frames) != 1:
        raise ProtocolError(f"the generated clips have different lengths {sorted(frames)}")
    frames = frames.pop()
    notes = []
    refs: dict[str, list[ClipRecord]] = {}
    for rig in split.rigs:
        ctx = contexts[rig.name]
        if split.kind == "zoo":
            refs[rig.name] = _zoo_references(split, rig, frames, ctx)
        else:
            refs[rig.name], skipped = _truebones_references(rig, ctx)
            notes += [f"{rig.name}: reference skipped: {s}" for s in skipped]
    candidates = sorted({a for rig in split.rigs for p in rig.prompts
                         if (a := tc.prompt_action(p)) is not None and a in classifier.actions})

    per_skel, fid_of, raw_of, div_of = {}, {}, {}, {}  # div_of: (rig, prompt index) -> diversity
    for rig in split.rigs:
        gen, ref = records[rig.name], refs[rig.name]
        try:
            g, r = np.stack([x.kinetic for x in gen]), np.stack([x.kinetic for x in ref])
            fid_of[rig.name], raw_of[rig.name] = fid(g, r), fid(g, r, normalize=False)
        except (FidError, ValueError) as e:
            fid_of[rig.name] = raw_of[rig.name] = float("nan")
            notes.append(f"{rig.name}: no FID ({e})")
        for pi in range(len(rig.prompts)):
            group = [r.positions for r in gen if r.prompt_index == pi]
            div_of[rig.name, pi] = diversity(np.stack(group)) if len(group) >= 2 else float("nan")
        divs = [div_of[rig.name, pi] for pi in range(len(rig.prompts))]
        per_skel[rig.name] = dict(group=rig.group, family=rig.family, style=rig.style, held_out=rig.held_out,
                                  asset=rig.asset, joints=int(gen[0].positions.shape[1]), prompts=len(rig.prompts),
                                  references=len(ref),
                                  **_metrics(gen, [fid_of[rig.name]], [raw_of[rig.name]], divs, classifier,
                                             candidates, 1))
    groups = {}
    for g in dict.fromkeys(r.group for r in split.rigs):
        names = [r.name for r in split.rigs if r.group == g]
        groups[g] = dict(_metrics([x for n in names for x in records[n]], [fid_of[n] for n in names],
                                  [raw_of[n] for n in names], [d for (n, _), d in div_of.items() if n in names],
                                  classifier, candidates, len(names)),
                         members=names)
    every = [x for rs in records.values() for x in rs]
    overall = _metrics(every, list(fid_of.values()), list(raw_of.values()),
                       list(div_of.values()), classifier, candidates, len(split.rigs))
    ref_all = [x for rs in refs.values() for x in rs]
    reference = {"clips": len(ref_all)}
    if ref_all:
        ref_metrics = _metrics(ref_all, [], [], [], classifier, None if split.kind == "zoo" else candidates,
                               len(split.rigs))
        keep = ("skate", "slide", "foot_clips", "travel", "lift", "articulation", "jitter", "penetration",
                "bone_error")
        reference.update({k: ref_metrics[k] for k in keep})
        if split.kind == "zoo":  # scripted clips carry their own captions: the judge's ceiling
            reference.update(text_top1=ref_metrics["text_top1"], text_top3=ref_metrics["text_top3"])
    prompts = []
    for rig in split.rigs:
        for pi, prompt in enumerate(rig.prompts):
            rs = [r for r in records[rig.name] if r.prompt_index == pi]
            pred = classifier.predict(np.stack([r.text_features for r in rs]))
            c = _control_summary(rs)
            prompts.append({"skeleton": rig.name, "prompt": prompt, "action": tc.prompt_action(prompt),
                            "judged": pred, "travel": c["travel"], "lift": c["lift"],
                            "articulation": c["articulation"], "jitter": c["jitter"],
                            "diversity": div_of[rig.name, pi]})
    return {"frames": int(frames), "candidates": candidates, "overall": overall, "groups": groups,
            "skeletons": per_skel, "by_action": _by_action(every, classifier), "per_prompt": prompts,
            "reference": reference, "notes": notes}


# ============================================================================ the whole protocol
def evaluate(spec: str, *, checkpoint=None, out, samples: int | None = None, steps=None, cfg=None,
             batch_size: int = 16, data_dir=None, text_model=None) -> dict:
    """Loads the split, generates its clips (resuming), scores them; returns the report.

    Args:
      spec: a split name of configs/eval/ or a config file, with an optional ":variant".
      checkpoint: a model file or training workdir (None: the bundled default model).
      out: the evaluation folder (rigs/, pairs.jsonl, clips/, manifest.json).
      samples: clips per prompt (default: the split's, 5).
      steps, cfg: sampler steps and CFG scale (None: the model's).
      data_dir: the Truebones folder (truebones split).
      text_model: the judge's .npz (None: the bundled one).
    """
    from unimate_jax.eval.text_consistency import ActionClassifier

    t0 = time.perf_counter()
    config = load_split_config(spec, data_dir)
    classifier = ActionClassifier.load(text_model)
    samples = int(samples or config.get("samples", 5))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    split = build_split(config, out)
    pairs = sample_pairs(split, samples, int(config.get("frames", 0)) or None)
    t1 = time.perf_counter()
    paths = generate(split, pairs, out, checkpoint=checkpoint, steps=steps, cfg=cfg, batch_size=batch_size)
    t2 = time.perf_counter()
    report = score(split, pairs, paths, classifier)
    t3 = time.perf_counter()
    meta = classifier.meta.get("report", {})
    header = {"split": split.name, "spec": str(spec), "kind": split.kind, "seed": split.seed,
              "checkpoint": _checkpoint_identity(checkpoint)["path"], "samples": samples,
              "steps": steps, "cfg": cfg, "prompts": split.num_prompts, "clips": len(pairs),
              "out": str(out),
              "text_model": {"path": str(text_model or "bundled"), "zoo_test_top1": meta.get("top1"),
                             "zoo_shuffled_top1": meta.get("shuffled_top1"),
                             "held_out_family_top1": meta.get("held_out_family_top1")},
              "seconds": {"split": t1 - t0, "generate": t2 - t1, "metrics": t3 - t2, "total": t3 - t0}}
    cost = sampling_cost(out)  # per clip over every run (this one may have resumed them all)
    header["seconds"]["sample_per_clip"] = cost["seconds"] / cost["clips"] if cost else None
    return _finite_or_none({**header, **report})


def _finite_or_none(x):
    """NaN / inf -> None (JSON null), recursively; numpy scalars -> Python numbers."""
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


# ============================================================================ tables
COLUMNS = (  # (key, header, scale, format)
    ("skeletons", "skel", 1, "d"), ("clips", "clips", 1, "d"), ("fid", "FID", 1, ".3f"),
    ("diversity", "Div", 1, ".3f"), ("skate", "Skate", 1, ".3f"), ("slide", "Slide(1e-2L)", 100, ".3f"),
    ("text_top1", "Top-1", 1, ".2f"), ("text_top3", "Top-3", 1, ".2f"), ("r_precision_1", "R@1", 1, ".2f"),
    ("travel", "travel", 1, ".2f"), ("lift", "lift", 1, ".2f"), ("articulation", "artic", 1, ".1f"),
    ("jitter", "jitter", 1, ".2f"), ("penetration", "penetr", 1, ".3f"),
)


def format_cell(value, scale, fmt) -> str:
    """One table cell: `value * scale` in `fmt`, "-" for a missing or non-finite value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value * scale if scale != 1 else value, fmt)


def _rows(report: dict) -> list[tuple[str, dict]]:
    rows = [(g, m) for g, m in report["groups"].items()]
    rows.append(("overall", report["overall"]))
    return rows


def format_table(report: dict) -> str:
    """The plain-text table printed to stdout (one row per group, then overall)."""
    rows = [["group"] + [h for _, h, _, _ in COLUMNS]]
    for name, m in _rows(report):
        rows.append([name] + [format_cell(m.get(k), s, f) for k, _, s, f in COLUMNS])
    ref = report.get("reference") or {}
    if ref.get("clips"):
        rows.append(["reference"] + [format_cell(ref.get(k), s, f) if k in ref else "" for k, _, s, f in COLUMNS])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [f"{report['split']} ({report['prompts']} prompts x {report['samples']} samples = "
             f"{report['clips']} clips, {report['frames']} frames; checkpoint {report['checkpoint']})"]
    for n, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(rows, first: str, columns) -> list[str]:
    """Markdown lines of a table: one row per (name, metrics dict), columns as in COLUMNS."""
    head = [first] + [h for _, h, _, _ in columns]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, m in rows:
        out.append("| " + " | ".join([name] + [format_cell(m.get(k), s, f) for k, _, s, f in columns]) + " |")
    return out


def format_markdown(report: dict) -> str:
    """The report as Markdown: groups, skeletons, the reference, the setup."""
    cols = list(COLUMNS)
    cols.insert(3, ("fid_raw", "FID raw", 1, ".1f"))

    steps = report["steps"] or "model default"
    cfg = report["cfg"] if report["cfg"] is not None else "model default"
    lines = [f"# Evaluation: {report['split']}", "",
             f"Checkpoint `{report['checkpoint']}`; {report['prompts']} prompts x {report['samples']} samples "
             f"= {report['clips']} clips of {report['frames']} frames; seed {report['seed']}; steps {steps}, "
             f"CFG {cfg}.", "",
             "FID: kinetic features vs the reference clips per skeleton, z-scored with the reference "
             "statistics (FID raw: not z-scored), unweighted mean over skeletons; Div: mean pairwise "
             "joint distance among a prompt's samples (topology diameters); Skate / Slide: clips of rigs "
             "with contact joints (Slide in 10^-2 rest root heights); Top-1 / Top-3 / R@1: the zoo "
             "action judge against each prompt's action (R@1: among the split's actions); travel / lift "
             "in body heights, articulation in degrees per frame, jitter: mean second difference of the "
             "joint positions per frame in 10^-2 body heights, penetration: the worst, body heights.", ""]
    lines += markdown_table(_rows(report), "group", cols)
    lines += ["", "## Per skeleton", ""]
    skel_cols = [("joints", "joints", 1, "d")] + cols[1:]
    lines += markdown_table(list(report["skeletons"].items()), "skeleton", skel_cols)
    ref = report.get("reference") or {}
    if ref.get("clips"):
        keep = [c for c in cols if c[0] in ref]
        lines += ["", f"## Reference clips ({ref['clips']})", "",
                  "The same metrics on the reference clips themselves (the ceiling for Skate, Slide, "
                  "the judge and the control figures):", ""]
        lines += markdown_table([("reference", ref)], "", keep)
    t = report.get("text_model", {})
    lines += ["", f"Text judge: {t.get('path')} (zoo test top-1 {format_cell(t.get('zoo_test_top1'), 1, '.3f')}, "
              f"shuffled labels {format_cell(t.get('zoo_shuffled_top1'), 1, '.3f')}); "
              f"{report['overall'].get('text_unmapped', 0)} clip(s) with prompts of no known action "
              "(not scored)."]
    if report.get("notes"):
        lines += ["", "Notes:", ""] + [f"- {n}" for n in report["notes"]]
    return "\n".join(lines) + "\n"


def default_out(spec: str) -> Path:
    """evaluation/<split>[_<variant>] for a spec."""
    path, _, variant = str(spec).partition(":")
    name = Path(path).stem
    return Path("evaluation") / (name + (f"_{re.sub(r'[^A-Za-z0-9]+', '-', variant).strip('-')}" if variant else ""))
