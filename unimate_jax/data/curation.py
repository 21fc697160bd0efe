"""The data-curation pipeline of paper Alg. 1: raw BVH / glTF sources -> canonical training shards.

`preprocess(sources, out_dir, config)` walks every source folder (or file) in sorted order,
skipping hidden files and folders and the output folder, and runs, per rigged asset (one BVH file,
or one glTF/GLB file with all its animations):

  stage              unit    what happens
  load               file    `io.load`; unreadable / corrupt files are reported (path + reason)
                             and SKIPPED, the run goes on
  single_tree        asset   glTF: the kinematic tree with the largest cumulative skinning weight
                             is kept (done by `load_gltf`; the report counts the pruned joints)
  root_realignment   asset   a spurious root (a single child and zero skin weight, or a single
                             child and a transform that is static over every clip, e.g. a scene
                             container) is removed by propagating its global transform onto its
                             child through FK; repeated while it applies
  phantom_joints     asset   zero-weight helper joints whose whole subtree is zero-weight are
                             pruned recursively (skinned assets only; BVH has no weights)
  static             clip    resampled to 30 fps; discarded when the largest displacement of any
                             joint from its first-frame position, divided by the topology
                             diameter, is below `static_threshold`, or when too short
  implausible        clip    discarded when the root speed (diameters / s) exceeds
                             `max_root_speed` or any joint's frame-to-frame angular speed (rad / s,
                             the jitter criterion) exceeds `max_angular_speed`
  names              asset   joint names standardised (`names.standardize`)
  facing             asset   facing pair (`names.facing_pair`): lateral, body axis or empty
  canonicalize       clip    `motion.canonicalize` + `motion.encode` -> (T, J, 12) features;
                             rigs above `max_joints` are discarded
  stats, shards      dataset `FeatureStats` over all kept clips; `shards.write_shards`

Captions come from caption files (format in `unimate_jax.data.captions`: `captions.json` or
`captions.csv` found in any source folder, plus `--captions FILE`), else from the clip label
(`Chicken_Walk.bvh` -> "A chicken walks."). The skeleton type (unit of balanced sampling) is the
caption file's `skeleton_type` if given, else the clip's folder name relative to its source root
minus a trailing `_<digits>` (zoo `biped_0/` -> `biped`, Truebones `Chicken/` -> `Chicken`), or for
files directly in a source root the stem prefix before the first `_` (`Chicken_Walk` ->
`Chicken`).

Outputs in `out_dir`: the shards, `stats.json`, `manifest.json` and `report.json` (per stage
kept / discarded with reasons, per file and clip), with no timestamps or absolute paths, so a rerun
on the same inputs gives byte-identical files. Thresholds live in an ml_collections ConfigDict
(`default_config()`; `configs/curation.py` adds variants).
"""
from __future__ import annotations

import collections
import dataclasses
import os
import re
import sys
from pathlib import Path
from typing import Sequence

import ml_collections
import numpy as np
from tqdm import tqdm

from unimate_jax import io as io_lib
from unimate_jax import kinematics, motion, names
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation, prune_phantom_joints
from unimate_jax.data import captions as captions_lib
from unimate_jax.data import shards as shards_lib
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_json, json_hash
from unimate_jax.io.gltf import skin_joint_count
from unimate_jax.skeleton import Skeleton

STAGES = ("load", "single_tree", "root_realignment", "phantom_joints", "static", "implausible",
          "names", "facing", "canonicalize", "stats", "shards")
_STAGE_UNITS = {"load": "file", "single_tree": "asset", "root_realignment": "asset",
                "phantom_joints": "asset", "static": "clip", "implausible": "clip", "names": "asset",
                "facing": "asset", "canonicalize": "clip", "stats": "clip", "shards": "clip"}
REPORT = "report.json"


class CurationError(UnimateError):
    """Bad curation input: missing sources, a bad config, or nothing left to write."""


def default_config():
    """The documented curation thresholds (an ml_collections ConfigDict)."""
    c = ml_collections.ConfigDict()
    c.fps = 30.0                 # canonical frame rate (clips are resampled)
    c.up_axis = "y"              # source up axis ("y" or "z")
    c.min_frames = 8             # clips shorter than this (after resampling) are discarded
    c.static_threshold = 0.01    # max joint displacement / topology diameter below which a clip is static
    c.max_root_speed = 20.0      # topology diameters per second (a sprinting cheetah is ~15)
    c.max_angular_speed = 50.0   # rad/s of any joint between consecutive frames (~95 deg/frame at 30 fps)
    c.max_joints = 128           # rigs with more joints are discarded (joint bucket limit)
    c.realign_root = True        # remove spurious single-child roots (zero weight or static)
    c.prune_zero_weight = True   # remove phantom (zero-weight) joints of skinned assets
    c.clips_per_shard = 256
    c.extensions = (".bvh", ".glb", ".gltf")
    return c


def config_hash(config) -> str:
    """Hash of the curation thresholds, recorded in the manifest (stable across versions)."""
    d = config.to_dict() if hasattr(config, "to_dict") else dict(config)
    return json_hash(d, 16, default=list)


# ============================================================================ report
@dataclasses.dataclass
class StageCount:
    kept: int = 0
    discarded: int = 0
    modified: int = 0
    reasons: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    notes: collections.Counter = dataclasses.field(default_factory=collections.Counter)


class Report:
    """Per stage kept / discarded counts with reasons, and per file / clip outcomes."""

    def __init__(self):
        self.stages = {s: StageCount() for s in STAGES}
        self.files: list[dict] = []
        self.summary: dict = {}

    def keep(self, stage: str, note: str | None = None, n: int = 1, modified: bool = True):
        """Counts kept items; `note` tallies what happened to them (and marks them modified)."""
        st = self.stages[stage]
        st.kept += n
        if note:
            st.modified += n if modified else 0
            st.notes[note] += n

    def discard(self, stage: str, reason: str, n: int = 1):
        st = self.stages[stage]
        st.discarded += n
        st.reasons[_reason_kind(reason)] += n

    def to_dict(self) -> dict:
        return {
            "stages": [{"stage": s, "unit": _STAGE_UNITS[s], "kept": c.kept, "discarded": c.discarded,
                        "modified": c.modified, "reasons": dict(sorted(c.reasons.items())),
                        "notes": dict(sorted(c.notes.items()))} for s, c in self.stages.items()],
            "files": self.files,
            "summary": self.summary,
        }

    def save(self, path) -> None:
        atomic_write_json(path, self.to_dict())

    def table(self) -> str:
        rows = [("stage", "unit", "kept", "discarded", "modified", "discard reasons (notes)")]
        for s, c in self.stages.items():
            reasons = ", ".join([f"{k} x{v}" for k, v in sorted(c.reasons.items())]
                                + [f"({k} x{v})" for k, v in sorted(c.notes.items())])
            rows.append((s, _STAGE_UNITS[s], str(c.kept), str(c.discarded), str(c.modified), reasons))
        widths = [max(len(r[i]) for r in rows) for i in range(5)]
        lines = ["  ".join(r[i].ljust(widths[i]) if i < 2 else r[i].rjust(widths[i]) for i in range(5))
                 + "  " + r[5] for r in rows]
        lines.insert(1, "-" * len(lines[0]))
        s = self.summary
        if s:
            lines.append(f"{s.get('files', 0)} files, {s.get('clips_in', 0)} clips in, "
                         f"{s.get('clips_out', 0)} clips kept ({s.get('frames_out', 0)} frames, "
                         f"{s.get('skeleton_types', 0)} skeleton types) in {s.get('shards', 0)} shards")
        return "\n".join(lines)


def _reason_kind(reason: str) -> str:
    """The reason category ('static', 'corrupt file', ...): the text before ':' or '('."""
    return re.split(r"[:(]", reason, maxsplit=1)[0].strip()


# ============================================================================ skeleton-level stages
def _is_static(values: np.ndarray, tol: float) -> bool:
    return bool(values.shape[0] == 0 or np.abs(values - values[:1]).max() <= tol)


def _drop_root(skeleton: Skeleton) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """The skeleton without its root, rooted at the root's only child (rest pose unchanged).

    Returns (skeleton, idx, order): old indices `idx[order]` give the new BFS joints.
    """
    c = skeleton.children(0)[0]
    idx = np.arange(1, skeleton.num_joints)
    parents = np.where(skeleton.parents[idx] == 0, -1, skeleton.parents[idx] - 1)
    offsets = skeleton.offsets[idx].copy()
    offsets[c - 1] = skeleton.offsets[0] + skeleton.offsets[c]
    ends = [(j - 1, off) for j, off in skeleton.end_sites if j != 0]
    new_skel, order = Skeleton.from_parents(parents, offsets, [skeleton.names[i] for i in idx], ends)
    return new_skel, idx, order


def realign_root(skeleton: Skeleton, clips: Sequence[Animation], weights: np.ndarray | None,
                 tol: float = 1e-6) -> tuple[Skeleton, list[Animation], list[str], np.ndarray | None]:
    """Removes spurious roots by moving their global transform onto their only child (FK-exact).

    A root is spurious when it has exactly one child and either carries zero skin weight (skinned
    assets) or, without weights, has the same rotation and position in every frame of every clip
    of the rig (a static container). Repeats while it applies.
    Args:
      skeleton: the rig (every clip has the same topology; each keeps its own offsets).
      clips: all clips of the rig.
      weights: (J,) cumulative skin weights, or None when unknown (BVH).
    Returns:
      (skeleton, clips, removed root names, weights) with the root's world motion folded into the
      child: R'(t) = R_root(t) R_child(t), p'(t) = p_root(t) + R_root(t) t_child(t).
    """
    removed = []
    while skeleton.num_joints > 1 and len(skeleton.children(0)) == 1:
        if weights is not None:
            spurious = weights[0] <= 0.0
        else:
            scale = max(skeleton.diameter(), 1e-9)
            spurious = bool(clips) and all(
                _is_static(rot.quat_standardize(a.rotations[:, 0]), tol)
                and _is_static(a.root_positions, tol * scale) for a in clips)
        if not spurious:
            break
        c = skeleton.children(0)[0]
        new_clips = []
        for a in clips:
            skel, idx, order = _drop_root(a.skeleton)
            sel = idx[order]
            tr = a.translations()
            root_q = a.rotations[:, 0]
            rots = a.rotations[:, sel].copy()
            rots[:, 0] = rot.quat_mul(root_q, a.rotations[:, c])
            root_pos = a.root_positions + rot.quat_apply(root_q, tr[:, c])
            local = None if a.local_translations is None else a.local_translations[:, sel]
            new = Animation(skel, rot.quat_normalize(rots), root_pos, a.fps, local, a.name)
            before = kinematics.world_positions(a)[:, sel]
            after = kinematics.world_positions(new)
            if not np.allclose(before, after, atol=1e-6 * max(1.0, float(np.abs(before).max()))):
                raise AssertionError("root realignment changed the world motion")  # a bug, not bad input
            new_clips.append(new)
        removed.append(skeleton.names[0])
        skeleton, idx, order = _drop_root(skeleton)
        if weights is not None:
            weights = weights[idx[order]]
        clips = new_clips
    return skeleton, list(clips), removed, weights


def prune_phantoms(skeleton: Skeleton, clips: Sequence[Animation], weights: np.ndarray
                   ) -> tuple[Skeleton, list[Animation], list[str]]:
    """Recursively prunes zero-weight joints whose whole subtree carries no skin weight;
    returns (skeleton, clips, names of the pruned joints) for the report."""
    new_skel, out, kept = prune_phantom_joints(skeleton, clips, weights)
    dropped = np.setdiff1d(np.arange(skeleton.num_joints), kept)
    return new_skel, out, [skeleton.names[j] for j in dropped]


# ============================================================================ clip-level measures
def clip_activity(animation: Animation) -> float:
    """Largest joint displacement from its first-frame position, in topology diameters."""
    pos = kinematics.world_positions(animation)
    d = animation.skeleton.diameter()
    if d <= 1e-12:
        d = 1.0
    return float(np.linalg.norm(pos - pos[:1], axis=-1).max() / d)


def root_speed(animation: Animation) -> float:
    """Largest frame-to-frame root speed in topology diameters per second."""
    if animation.num_frames < 2:
        return 0.0
    d = max(animation.skeleton.diameter(), 1e-12)
    step = np.linalg.norm(np.diff(animation.root_positions, axis=0), axis=-1)
    return float(step.max() * animation.fps / d)


def angular_speed(animation: Animation) -> tuple[float, int]:
    """(largest frame-to-frame local rotation speed in rad/s, the joint where it happens)."""
    if animation.num_frames < 2:
        return 0.0, 0
    q = animation.rotations
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=-1)).clip(0.0, 1.0)
    ang = 2.0 * np.arccos(dots) * animation.fps  # (T-1, J)
    j = int(np.argmax(ang.max(axis=0)))
    return float(ang[:, j].max()), j


# ============================================================================ the pipeline
@dataclasses.dataclass(frozen=True)
class _Source:
    root: Path
    file: Path

    @property
    def rel(self) -> str:
        if self.root == self.file:
            return self.file.name
        return self.file.relative_to(self.root).as_posix()


def _walk(sources: Sequence, out_dir: Path, extensions) -> tuple[list[_Source], list[Path]]:
    """Clip files and caption files under the sources, sorted; hidden entries and out_dir skipped."""
    files, caption_files = [], []
    exts = tuple(e.lower() for e in extensions)
    out_dir = out_dir.resolve()
    for src in sources:
        root = Path(src).resolve()
        if not root.exists():
            raise CurationError(f"source not found: {src}")
        if root.is_file():
            files.append(_Source(root, root))
            continue
        for dirpath, dirnames, filenames in os.walk(root):
            d = Path(dirpath)
            dirnames[:] = sorted(n for n in dirnames if not n.startswith(".") and (d / n).resolve() != out_dir)
            for n in sorted(filenames):
                if n.startswith("."):
                    continue  # temp files of interrupted writers, editor backups
                if n in captions_lib.CAPTION_FILE_NAMES:
                    caption_files.append(d / n)
                elif n.lower().endswith(exts):
                    files.append(_Source(root, d / n))
    files.sort(key=lambda s: (s.root.as_posix(), s.rel))
    return files, sorted(caption_files)


_TRAILING_INDEX = re.compile(r"_\d+$")


def skeleton_type_of(src: _Source) -> str:
    """Folder name minus a trailing `_<digits>`, or the Truebones stem prefix for root-level files."""
    rel = Path(src.rel)
    if len(rel.parts) > 1:
        return _TRAILING_INDEX.sub("", rel.parts[-2]) or rel.parts[-2]
    stem = rel.stem
    if "_" in stem:
        return stem.split("_", 1)[0]
    return src.root.name if src.root != src.file else stem


def _skin_joint_count(path: Path) -> int | None:
    """Number of distinct joint nodes over all skins of a glTF (for the single-tree report)."""
    try:
        return skin_joint_count(path)
    except (UnimateError, OSError):  # the report is informative only; load_gltf read the file
        return None


def preprocess(sources: Sequence, out_dir, config=None, caption_files: Sequence = (),
               progress: bool = False, verbose: bool = False) -> Report:
    """Curates `sources` (folders or files) into shards in `out_dir` (module docstring).

    Args:
      sources: folders (walked recursively) or single files.
      out_dir: dataset folder (shards, stats.json, manifest.json, report.json).
      config: a ConfigDict like `default_config()` (missing keys take the defaults).
      caption_files: extra caption files (JSON / CSV), consulted before the ones found in sources.
      progress: tqdm progress bar over files.
    Returns:
      the `Report` (also written as report.json).
    Raises:
      CurationError when a source is missing or no clip survives.
    """
    cfg = default_config()
    if config is not None:
        for k, v in (config.to_dict() if hasattr(config, "to_dict") else dict(config)).items():
            if k not in cfg:
                raise CurationError(f"unknown curation config key {k!r}; known: {', '.join(sorted(cfg))}")
            cfg[k] = v
    if not sources:
        raise CurationError("no sources given")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files, found_captions = _walk(sources, out, cfg.extensions)
    index = captions_lib.CaptionIndex()
    for f in list(caption_files) + found_captions:
        if not Path(f).is_file():
            raise CurationError(f"caption file not found: {f}")
        index.add_file(f)

    report = Report()
    records: list = []
    bar = None
    if progress:
        bar = tqdm(total=len(files), desc="preprocess", unit="file", file=sys.stderr)
    clips_in = 0
    group_key, group = None, []
    for src in files:
        entry = {"path": f"{src.root.name}/{src.rel}" if src.root != src.file else src.rel, "clips": []}
        report.files.append(entry)
        asset = _load(src, report, entry)
        if bar is not None:
            bar.update(1)
        if asset is None:
            continue
        clips_in += len(asset.animations)
        key = _rig_key(src, asset)
        if group and key != group_key:
            records += _curate_rig(group, cfg, index, report)
            group = []
        group_key = key
        group.append((src, entry, asset))
    if group:
        records += _curate_rig(group, cfg, index, report)
    if bar is not None:
        bar.close()

    report.keep("stats", n=len(records))
    report.summary = {"files": len(files), "clips_in": clips_in, "clips_out": len(records),
                      "frames_out": int(sum(r.num_frames for r in records)),
                      "skeleton_types": len({r.skeleton_type for r in records}),
                      "caption_files": index.num_files, "config_hash": config_hash(cfg)}
    if not records:
        report.summary["shards"] = 0
        report.save(out / REPORT)
        raise CurationError(f"no clip survived curation of {len(files)} files; see {out / REPORT}")
    manifest = shards_lib.write_shards(records, out, clips_per_shard=int(cfg.clips_per_shard),
                                       config_hash=config_hash(cfg))
    report.keep("shards", n=manifest["num_clips"])
    report.summary["shards"] = manifest["num_shards"]
    report.save(out / REPORT)
    return report


def _load(src: _Source, report: Report, entry: dict):
    """The load stage: a RiggedAsset, or None (reported and skipped)."""
    try:
        asset = io_lib.load(src.file)
    except (UnimateError, OSError) as e:
        # A bad or unreadable file is reported and skipped, never fatal. Only these: the readers
        # turn every malformed input into a FormatError, so anything else is a bug in this
        # package and must surface as one, not be filed as a "corrupt file".
        reason = _relative_reason(f"corrupt file: {e}", src)
        report.discard("load", reason)
        entry.update(status="skipped", stage="load", reason=reason)
        return None
    if not asset.animations:
        report.discard("load", "no animation: the file has a rig but no clip")
        entry.update(status="skipped", stage="load", reason="no animation")
        return None
    report.keep("load")
    return asset


def _rig_key(src: _Source, asset) -> tuple:
    """Files that share a rig: BVH clips of one character (same folder, type, topology, names).

    Sorted file order keeps a character's clips adjacent (`<Character>/<clip>.bvh` or
    `<Character>_<clip>.bvh`), so rigs are curated one at a time as the walk streams by. Every
    skinned (glTF) file is its own rig.
    """
    if asset.num_vertices > 0:
        return ("file", str(src.file))
    skel = asset.skeleton
    return ("bvh", str(src.root), str(src.file.parent), skeleton_type_of(src), skel.names,
            skel.parents.tobytes())


def _curate_rig(members: list, cfg, index, report: Report) -> list:
    """Runs the skeleton- and clip-level stages on one rig (one or more files); returns records."""
    src0, _, asset0 = members[0]
    skinned = asset0.num_vertices > 0
    skel = asset0.skeleton
    weights = asset0.joint_weights() if skinned else None
    clips, owners = [], []  # owners[k] = (src, entry, animation name, multi)
    for src, entry, asset in members:
        multi = len(asset.animations) > 1
        for k, a in enumerate(asset.animations):
            clips.append(a)
            owners.append((src, entry, a.name or f"animation_{k}", multi))
    entries = {id(e): e for _, e, _ in members}.values()

    # ---- single tree (glTF: done inside load_gltf; count what it dropped)
    note = None
    if src0.file.suffix.lower() in (".glb", ".gltf"):
        total = _skin_joint_count(src0.file)
        if total is not None and total > skel.num_joints:
            note = f"pruned {total - skel.num_joints} joints of other trees"
            members[0][1]["single_tree"] = note
    report.keep("single_tree", "pruned other trees" if note else None)

    # ---- root realignment
    removed = []
    if cfg.realign_root:
        skel, clips, removed, weights = realign_root(skel, clips, weights)
        for e in entries:
            if removed:
                e["realigned_roots"] = removed
    report.keep("root_realignment", "realigned" if removed else None)

    # ---- phantom joints
    pruned = []
    if cfg.prune_zero_weight and weights is not None:
        skel, clips, pruned = prune_phantoms(skel, clips, weights)
        for e in entries:
            if pruned:
                e["pruned_joints"] = pruned
    report.keep("phantom_joints", "pruned" if pruned else None)

    # ---- clip-level filters
    survivors = []
    for clip, (src, entry, anim_name, multi) in zip(clips, owners):
        clip_id = f"{entry['path']}#{anim_name}" if multi else entry["path"]
        row = {"clip_id": clip_id, "frames": clip.num_frames}
        entry["clips"].append(row)
        try:
            clip = motion.resample(clip, float(cfg.fps))
        except UnimateError as e:
            _drop(report, row, "static", f"unusable clip: {e}")
            continue
        activity = clip_activity(clip)
        row["activity"] = round(activity, 6)
        if activity < cfg.static_threshold:
            _drop(report, row, "static", f"static: displacement {activity:.4f} < {cfg.static_threshold}")
            continue
        if clip.num_frames < cfg.min_frames:
            _drop(report, row, "static", f"too short: {clip.num_frames} frames < {cfg.min_frames}")
            continue
        report.keep("static")
        speed = root_speed(clip)
        ang, joint = angular_speed(clip)
        if speed > cfg.max_root_speed:
            _drop(report, row, "implausible", f"root speed: {speed:.3g} diameters/s > {cfg.max_root_speed}")
            continue
        if ang > cfg.max_angular_speed:
            _drop(report, row, "implausible", f"angular jitter: joint {skel.names[joint]!r} turns "
                                              f"{ang:.3g} rad/s > {cfg.max_angular_speed}")
            continue
        report.keep("implausible")
        survivors.append((clip_id, clip, row, src, entry, anim_name, multi))
    for e in entries:
        e["status"] = "skipped"
    if not survivors:
        return []

    # ---- names and facing (skeleton level, for rigs with at least one kept clip)
    try:
        std = names.standardize(list(skel.names))
    except UnimateError as e:
        report.discard("names", f"name standardisation failed: {e}")
        for surv in survivors:
            surv[2].update(status="discarded", stage="names", reason=f"name standardisation failed: {e}")
        return []
    report.keep("names")
    facing = names.facing_pair(std, list(skel.names))
    report.keep("facing", facing.source if facing.source in ("body_axis", "empty") else "lateral",
                modified=False)
    facing_info = {"source": facing.source,
                   "right": None if facing.right is None else skel.names[facing.right],
                   "left": None if facing.left is None else skel.names[facing.left]}
    for e in entries:
        e["facing"] = facing_info

    # ---- canonicalisation + features + captions
    out = []
    for clip_id, clip, row, src, entry, anim_name, multi in survivors:
        if skel.num_joints > cfg.max_joints:
            _drop(report, row, "canonicalize", f"too many joints: {skel.num_joints} > {cfg.max_joints}")
            continue
        try:
            can = motion.canonicalize(clip, facing, up_axis=cfg.up_axis, fps=float(cfg.fps))
            feats = motion.encode(can.animation, can.facing, canonical=False).astype(np.float32)
        except UnimateError as e:
            _drop(report, row, "canonicalize", f"canonicalisation failed: {e}")
            continue
        if not np.all(np.isfinite(feats)):
            _drop(report, row, "canonicalize", "canonicalisation failed: non-finite features")
            continue
        report.keep("canonicalize")
        skeleton_type = skeleton_type_of(src)
        hit = index.lookup(src.file, src.root, anim_name if multi else None)
        stype = hit.skeleton_type if hit is not None and hit.skeleton_type else skeleton_type
        if hit is not None:
            caps, row["captions"] = hit.captions, "file"
        else:
            subject = ("person" if any("mixamo" in n.lower() for n in skel.names)
                       else captions_lib.subject_from_type(skeleton_type))
            label = anim_name if multi else captions_lib.clip_label(src.file.stem, skeleton_type)
            caps, row["captions"] = captions_lib.default_captions(label, subject), "label"
        row["status"] = "kept"
        entry["status"] = "ok"
        out.append(shards_lib.ClipRecord(clip_id, src.root.name, stype, can.animation.skeleton, tuple(std),
                                         facing, feats, tuple(caps)))
    return out


def _drop(report: Report, row: dict, stage: str, reason: str) -> None:
    report.discard(stage, reason)
    row.update(status="discarded", stage=stage, reason=reason)


def _relative_reason(reason: str, src: _Source) -> str:
    """Strips the absolute source root from error messages (reports stay machine-independent)."""
    return reason.replace(str(src.root.parent) + os.sep, "")
