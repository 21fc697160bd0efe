"""The curated dataset on disk: `.npz` shards of canonical clips + a manifest, and their reader.

Layout of a dataset folder::

    manifest.json        format, version, counts, shard list (file, clips, frames, bytes, sha256),
                         per-clip index (clip_id, skeleton_type, frames, joints), stats file name,
                         config hash. Written last: its presence marks a complete dataset.
    stats.json           `motion.FeatureStats` (dataset-level root / non-root mean and std).
    shard-00000.npz ...  one zip of `.npy` arrays per shard (no pickle):

        features         float32 (sum_i T_i * J_i, 12)   un-normalised (T, J, 12) per clip, flattened
        num_frames       int32 (N,)                      T_i
        num_joints       int32 (N,)                      J_i
        parents          int32 (sum_i J_i,)              BFS parents of each canonical skeleton
        offsets          float64 (sum_i J_i, 3)          rest offsets of each canonical skeleton
        end_site_joints  int32 (sum_i E_i,)              BVH End Sites (joint, offset) ...
        end_sites        float64 (sum_i E_i, 3)
        num_end_sites    int32 (N,)
        meta             uint8 UTF-8 JSON: per clip {clip_id, source, skeleton_type, names,
                         standard_names, facing {right, left, source, body_axis}, captions}

    Variable-size arrays are concatenated; a clip's slice comes from the cumulative sums of
    `num_frames * num_joints`, `num_joints` and `num_end_sites`.

Writes are crash-safe: every file goes to a temp name in the folder and is `os.replace`d into
place; an existing manifest is removed before the first shard is written and the new one is
written last, so an interrupted run leaves no manifest and a reader refuses the folder. Files are
byte-reproducible (sorted JSON keys, fixed zip timestamps), so re-running curation on the same
inputs gives identical shards.
"""
from __future__ import annotations

import collections
import dataclasses
import hashlib
import io
import json
import threading
import zipfile
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_bytes, atomic_write_json
from unimate_jax.motion import FeatureStats, MotionError
from unimate_jax.names import FacingPair
from unimate_jax.skeleton import Skeleton

FORMAT = "unimate-shards"
VERSION = 1
MANIFEST = "manifest.json"
STATS = "stats.json"
FEATURE_DIM = 12
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed timestamp: byte-identical reruns


class ShardError(UnimateError, ValueError):
    """A missing, incomplete or corrupt dataset folder or shard."""


@dataclasses.dataclass(frozen=True, eq=False)
class ClipRecord:
    """One curated clip.

    Attributes:
      clip_id: unique id (`<source>/<relative path>[#animation]`).
      source: the source collection (the source folder's name).
      skeleton_type: character / family: the unit of balanced sampling.
      skeleton: the canonical `Skeleton` (BFS order, unit topology diameter).
      standard_names: J standardised joint names.
      facing: `names.FacingPair` (right, left, source, body_axis).
      features: (T, J, 12) float32 un-normalised motion features.
      captions: caption paraphrases.
    """

    clip_id: str
    source: str
    skeleton_type: str
    skeleton: Skeleton
    standard_names: tuple[str, ...]
    facing: object
    features: np.ndarray
    captions: tuple[str, ...]

    @property
    def num_frames(self) -> int:
        return int(self.features.shape[0])

    @property
    def num_joints(self) -> int:
        return int(self.features.shape[1])


def _facing_dict(facing) -> dict:
    def idx(v):
        return None if v is None else int(v)
    return {"right": idx(getattr(facing, "right", None)), "left": idx(getattr(facing, "left", None)),
            "source": str(getattr(facing, "source", "empty")), "body_axis": bool(getattr(facing, "body_axis", False))}


def _facing_from_dict(d: dict):
    return FacingPair(d["right"], d["left"], d["source"], d["body_axis"])


def _check_record(r: ClipRecord, k: int) -> np.ndarray:
    f = np.asarray(r.features, np.float32)
    j = r.skeleton.num_joints
    if f.ndim != 3 or f.shape[1:] != (j, FEATURE_DIM) or f.shape[0] < 1:
        raise ShardError(f"record {k} ({r.clip_id!r}): features have shape {f.shape}, "
                         f"expected (T>=1, {j}, {FEATURE_DIM})")
    if not np.all(np.isfinite(f)):
        raise ShardError(f"record {k} ({r.clip_id!r}): features contain NaN or inf")
    if len(r.standard_names) != j:
        raise ShardError(f"record {k} ({r.clip_id!r}): {len(r.standard_names)} standard names for {j} joints")
    return f


# ----------------------------------------------------------------------------- writing
def _json_bytes(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, ensure_ascii=False, separators=(",", ":")).encode()


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A deterministic .npz (np.savez stamps the current time into the zip entries)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_TIME)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arrays[name]), allow_pickle=False)
    return buf.getvalue()


def _shard_arrays(records: Sequence[ClipRecord], features: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
    meta, ends_j, ends_o, n_ends = [], [], [], []
    for r in records:
        meta.append({"clip_id": r.clip_id, "source": r.source, "skeleton_type": r.skeleton_type,
                     "names": list(r.skeleton.names), "standard_names": list(r.standard_names),
                     "facing": _facing_dict(r.facing), "captions": list(r.captions)})
        n_ends.append(len(r.skeleton.end_sites))
        for j, off in r.skeleton.end_sites:
            ends_j.append(j)
            ends_o.append(off)
    return {
        "features": np.concatenate([f.reshape(-1, FEATURE_DIM) for f in features]).astype(np.float32),
        "num_frames": np.asarray([f.shape[0] for f in features], np.int32),
        "num_joints": np.asarray([f.shape[1] for f in features], np.int32),
        "parents": np.concatenate([r.skeleton.parents for r in records]).astype(np.int32),
        "offsets": np.concatenate([r.skeleton.offsets for r in records]).astype(np.float64),
        "end_site_joints": np.asarray(ends_j, np.int32).reshape(-1),
        "end_sites": np.asarray(ends_o, np.float64).reshape(-1, 3),
        "num_end_sites": np.asarray(n_ends, np.int32),
        "meta": np.frombuffer(_json_bytes(meta), np.uint8),
    }


def shard_name(k: int) -> str:
    return f"shard-{k:05d}.npz"


def write_shards(records: Iterable[ClipRecord], out_dir, clips_per_shard: int = 256, stats=None,
                 config_hash: str = "") -> dict:
    """Writes records as shards + stats.json + manifest.json (last) and returns the manifest.

    Args:
      records: ClipRecords in their final order (consumed once, streamed shard by shard).
      out_dir: dataset folder (created); stale shards of an earlier run are removed at the end.
      clips_per_shard: clips per shard file.
      stats: a precomputed `motion.FeatureStats`; by default computed over the records.
      config_hash: hash of the curation config, recorded in the manifest.
    Raises:
      ShardError on bad records or when there is no record at all.
    """
    if clips_per_shard < 1:
        raise ShardError(f"clips_per_shard must be at least 1, got {clips_per_shard}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST
    if manifest_path.exists():
        manifest_path.unlink()  # the old dataset is invalid from here until the new manifest lands
    shards, index, types = [], [], collections.Counter()
    ids = set()

    def flush(batch, feats):
        k = len(shards)
        data = _npz_bytes(_shard_arrays(batch, feats))
        atomic_write_bytes(out / shard_name(k), data)
        shards.append({"file": shard_name(k), "num_clips": len(batch),
                       "num_frames": int(sum(f.shape[0] for f in feats)), "bytes": len(data),
                       "sha256": hashlib.sha256(data).hexdigest()})

    def stream():
        batch, feats = [], []
        for r in records:
            f = _check_record(r, len(index))
            if r.clip_id in ids:
                raise ShardError(f"duplicate clip_id {r.clip_id!r}")
            ids.add(r.clip_id)
            index.append({"clip_id": r.clip_id, "skeleton_type": r.skeleton_type,
                          "frames": int(f.shape[0]), "joints": int(f.shape[1])})
            types[r.skeleton_type] += 1
            batch.append(r)
            feats.append(f)
            yield f
            if len(batch) == clips_per_shard:
                flush(batch, feats)
                batch, feats = [], []
        if batch:
            flush(batch, feats)

    if stats is None:
        try:
            stats = FeatureStats.compute(stream())
        except MotionError:
            if not index:
                raise ShardError("no clips to write") from None
            raise
    else:
        for _ in stream():
            pass
    if not index:
        raise ShardError("no clips to write")
    atomic_write_json(out / STATS, stats.to_dict())
    manifest = {
        "format": FORMAT, "version": VERSION,
        "num_clips": len(index), "num_frames": int(sum(c["frames"] for c in index)),
        "num_shards": len(shards), "clips_per_shard": int(clips_per_shard),
        "shards": shards, "clips": index, "skeleton_types": dict(sorted(types.items())),
        "stats": STATS, "config_hash": config_hash, "feature_dim": FEATURE_DIM,
    }
    atomic_write_json(manifest_path, manifest)
    keep = {s["file"] for s in shards}
    for stale in out.glob("shard-*.npz"):
        if stale.name not in keep:
            stale.unlink()
    return manifest


# ----------------------------------------------------------------------------- reading
class _Shard:
    """The arrays of one loaded shard plus the per-clip slice offsets."""

    def __init__(self, arrays: dict, path: Path):
        self.arrays = arrays
        try:
            self.meta = json.loads(bytes(arrays["meta"]).decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ShardError(f"{path}: corrupt metadata ({e})") from None
        t, j, e = arrays["num_frames"].astype(np.int64), arrays["num_joints"].astype(np.int64), \
            arrays["num_end_sites"].astype(np.int64)
        self.feat_off = np.concatenate([[0], np.cumsum(t * j)])
        self.joint_off = np.concatenate([[0], np.cumsum(j)])
        self.end_off = np.concatenate([[0], np.cumsum(e)])
        if (len(self.meta) != len(t) or self.feat_off[-1] != arrays["features"].shape[0]
                or self.joint_off[-1] != arrays["parents"].shape[0]
                or self.end_off[-1] != arrays["end_sites"].shape[0]):
            raise ShardError(f"{path}: inconsistent array sizes")

    def record(self, i: int) -> ClipRecord:
        a, m = self.arrays, self.meta[i]
        t, j = int(a["num_frames"][i]), int(a["num_joints"][i])
        js = slice(self.joint_off[i], self.joint_off[i + 1])
        es = slice(self.end_off[i], self.end_off[i + 1])
        ends = tuple((int(k), tuple(float(v) for v in off))
                     for k, off in zip(a["end_site_joints"][es], a["end_sites"][es]))
        skel = Skeleton(a["parents"][js].copy(), a["offsets"][js].copy(), m["names"], ends)
        feats = a["features"][self.feat_off[i]:self.feat_off[i + 1]].reshape(t, j, FEATURE_DIM).copy()
        return ClipRecord(m["clip_id"], m["source"], m["skeleton_type"], skel, tuple(m["standard_names"]),
                          _facing_from_dict(m["facing"]), feats, tuple(m["captions"]))


class ShardedDataset:
    """Random access to a dataset folder written by `write_shards` (a grain data source).

    Shards are read lazily on first access, checked against the manifest's sha256, and kept in a
    small LRU cache. Picklable (the cache is dropped), so grain worker processes can use it.
    """

    def __init__(self, path, cache_shards: int = 4):
        self.path = Path(path)
        self.cache_shards = max(1, int(cache_shards))
        mpath = self.path / MANIFEST
        if not mpath.is_file():
            raise ShardError(f"{self.path}: no {MANIFEST} (not a dataset folder, or an interrupted write)")
        try:
            self.manifest = json.loads(mpath.read_text())
        except json.JSONDecodeError as e:
            raise ShardError(f"{mpath}: line {e.lineno}: invalid JSON ({e.msg})") from None
        if self.manifest.get("format") != FORMAT or self.manifest.get("version") != VERSION:
            raise ShardError(f"{mpath}: unsupported dataset format {self.manifest.get('format')!r} "
                             f"version {self.manifest.get('version')!r} (expected {FORMAT!r} {VERSION})")
        for s in self.manifest["shards"]:
            f = self.path / s["file"]
            if not f.is_file():
                raise ShardError(f"{f}: shard listed in the manifest is missing")
            if f.stat().st_size != s["bytes"]:
                raise ShardError(f"{f}: size {f.stat().st_size} bytes, the manifest says {s['bytes']}")
        counts = np.asarray([s["num_clips"] for s in self.manifest["shards"]], np.int64)
        self._starts = np.concatenate([[0], np.cumsum(counts)])
        if self._starts[-1] != len(self.manifest["clips"]):
            raise ShardError(f"{mpath}: shard clip counts do not add up to {len(self.manifest['clips'])}")
        self._init_cache()

    def _init_cache(self):
        self._cache: "collections.OrderedDict[int, _Shard]" = collections.OrderedDict()
        self._lock = threading.Lock()
        self._stats = None

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("_cache", "_lock", "_stats"):
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._init_cache()

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _shard(self, k: int) -> _Shard:
        with self._lock:
            hit = self._cache.get(k)
            if hit is not None:
                self._cache.move_to_end(k)
                return hit
        info = self.manifest["shards"][k]
        path = self.path / info["file"]
        data = path.read_bytes()
        if hashlib.sha256(data).hexdigest() != info["sha256"]:
            raise ShardError(f"{path}: checksum does not match the manifest (corrupt or replaced shard)")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {name: z[name] for name in z.files}
        except (ValueError, zipfile.BadZipFile, OSError) as e:
            raise ShardError(f"{path}: unreadable shard ({e})") from None
        shard = _Shard(arrays, path)
        with self._lock:
            self._cache[k] = shard
            while len(self._cache) > self.cache_shards:
                self._cache.popitem(last=False)
        return shard

    def __getitem__(self, i) -> ClipRecord:
        n = len(self)
        i = int(i)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"clip index {i} out of range for {n} clips")
        k = int(np.searchsorted(self._starts, i, side="right") - 1)
        return self._shard(k).record(i - int(self._starts[k]))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    @property
    def stats(self):
        """The dataset's `motion.FeatureStats`."""
        if self._stats is None:
            self._stats = FeatureStats.load(self.path / self.manifest["stats"])
        return self._stats

    @property
    def skeleton_types(self) -> tuple[str, ...]:
        """Per clip skeleton type (character / family), for balanced sampling."""
        return tuple(c["skeleton_type"] for c in self.manifest["clips"])

    @property
    def clip_ids(self) -> tuple[str, ...]:
        return tuple(c["clip_id"] for c in self.manifest["clips"])

    @property
    def num_frames(self) -> np.ndarray:
        """(N,) frames per clip, without loading shards."""
        return np.asarray([c["frames"] for c in self.manifest["clips"]], np.int64)

    @property
    def num_joints(self) -> np.ndarray:
        """(N,) joints per clip, without loading shards (joint-bucket assignment)."""
        return np.asarray([c["joints"] for c in self.manifest["clips"]], np.int64)
