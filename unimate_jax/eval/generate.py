"""Generation (step 2 of the protocol): every (rig, prompt) of a split, `samples` clips each.

Sample k uses seed `split seed + k` (the Truebones split: 10, 11, ...). The pairs go to
`OUT/pairs.jsonl` and through the library side of `unimate sample`
(`inference.batch.sample_pairs`) into `OUT/clips/`, which skips the clips already made (the
clip and its sidecar key are there), so an interrupted evaluation resumes. `OUT/manifest.json`
records what the clips were made with (checkpoint, steps, cfg and, for a converted released
model, its `settings`: normalization, solver, text encoder, face), and a folder holding clips of
a different setup is refused.

A converted released model runs through `official.released.ReleasedFamily` (a `loader` of the
CLI builds it) with `face="auto"`: a split has many rigs, so each rig gets its own facing pair,
and a rig whose joint names give none (the zoo's robot arm and desk lamp) the official
sentinel: no facing alignment (`official.rig.face_or_sentinel`).
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Callable, Sequence

from unimate_jax import io
from unimate_jax.eval.splits import EvalPair, ProtocolError, Split
from unimate_jax.fileio import atomic_write_json, atomic_write_text
from unimate_jax.inference import batch
from unimate_jax.inference.batch import output_path
from unimate_jax.inference.bundled import DEFAULT_MODEL


def clip_path(clips_dir: Path, index: int, asset) -> Path:
    """Where batch sampling writes pair `index` (`inference.batch.output_path`: `{index:05d}_{asset stem}{suffix}`)."""
    return output_path(Path(clips_dir), index, asset)


def checkpoint_identity(checkpoint) -> dict:
    """{"path"} of a model file or workdir (None: the bundled model), with its size and mtime
    (a file) or its checkpoint steps (a workdir): what the manifest compares."""
    if checkpoint is None:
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


def _manifest(split: Split, pairs: Sequence[EvalPair], checkpoint, steps, cfg,
              settings: dict | None = None) -> dict:
    rows = [p.row for p in pairs]
    digest = hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()[:16]
    out = {"split": split.name, "kind": split.kind, "seed": split.seed, "pairs": len(rows),
           "pairs_sha256": digest, "checkpoint": checkpoint_identity(checkpoint),
           "steps": steps, "cfg": cfg}
    if settings is not None:   # only then: the manifests of our own models stay as they were
        out["converted"] = {k: (list(v) if isinstance(v, tuple) else v)
                            for k, v in sorted(settings.items())}
    return out


def check_manifest(out: Path, manifest: dict) -> None:
    """Refuses an output folder whose clips were made with another setup; writes the manifest.

    A folder without clips (an earlier run stopped before sampling, e.g. on a rig the model
    cannot take) takes the new manifest."""
    path = Path(out) / "manifest.json"
    clips = Path(out) / "clips"
    has_clips = clips.is_dir() and any(p.is_file() and p.suffix.lower() != ".json"
                                       for p in clips.iterdir())
    if path.is_file() and has_clips:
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


def generate(split: Split, pairs: Sequence[EvalPair], out, *, checkpoint=None, steps=None, cfg=None,
             batch_size: int = 16, settings: dict | None = None,
             loader: Callable | None = None) -> list[Path]:
    """Writes OUT/pairs.jsonl and samples it into OUT/clips with `inference.batch.sample_pairs`
    (clips already made are kept, and no model is loaded when every clip is); returns the clip
    path of every pair. OUT/sampling.json adds up the clips sampled and the seconds it took
    (model load and compiles included) over every run that wrote to OUT (`sampling_cost`).

    settings: what else decides the clips (a converted model's normalization, solver, text
      encoder, face), recorded in the manifest;
    loader: loader(split) -> the animator, called only when some clip is missing (default: our
      `Animator` of `checkpoint`)."""
    out = Path(out)
    check_manifest(out, _manifest(split, pairs, checkpoint, steps, cfg, settings))
    pairs_file = out / "pairs.jsonl"
    atomic_write_text(pairs_file, "".join(json.dumps(p.row) + "\n" for p in pairs))
    clips = out / "clips"
    paths = [clip_path(clips, k, p.row["asset"]) for k, p in enumerate(pairs)]
    t0 = time.perf_counter()
    # Read back from the file, as `unimate sample --pairs` reads it: the same checks and order.
    load = (lambda: loader(split)) if loader is not None else (lambda: load_animator(checkpoint))
    report = batch.sample_pairs(load, batch.read_pairs(pairs_file), clips,
                       batch_size=int(batch_size), steps=None if steps is None else int(steps),
                       cfg=None if cfg is None else float(cfg))
    seconds = time.perf_counter() - t0
    sampled = report.sampled    # counts clips re-made over an old one (no or another key)
    if sampled:
        cost = sampling_cost(out) or {"clips": 0, "seconds": 0.0}
        atomic_write_json(out / "sampling.json", {"clips": cost["clips"] + sampled,
                                                  "seconds": cost["seconds"] + seconds})
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise ProtocolError(f"batch sampling did not write {len(missing)} clip(s), e.g. {missing[0]}")
    return paths


def load_animator(checkpoint=None):
    """The `Animator` of a model file or training workdir (None: the bundled model)."""
    # lazy: both import JAX, which a resumed `unimate evaluate` (every clip on disk) never needs
    from unimate_jax.inference.animator import Animator
    from unimate_jax.train.export import resolve  # lazy: JAX (see above)

    return Animator(resolve(checkpoint))


def split_rigs(split: Split, face=None) -> list[tuple]:
    """(rig, skeleton, fps, face) of every rig of the split, face from
    `official.rig.face_or_sentinel`: `face` when given ("none": no facing alignment for all),
    else None (the rig's own facing pair) or "none" where its joint names give no pair."""
    # lazy: the `official` package imports JAX, which a resumed evaluate never needs
    from unimate_jax.official.rig import face_or_sentinel

    out = []
    for rig in split.rigs:
        loaded = io.load(rig.asset)
        fps = loaded.animations[0].fps if loaded.animations else 30.0
        out.append((rig, loaded.skeleton, fps, face_or_sentinel(loaded.skeleton, face)))
    return out


def sampling_cost(out) -> dict | None:
    """{"clips", "seconds"} that batch sampling spent on OUT's clips (model load and compiles
    included) over every run, or None before the first."""
    try:
        cost = json.loads((Path(out) / "sampling.json").read_text())
        return {"clips": int(cost["clips"]), "seconds": float(cost["seconds"])}
    except (OSError, ValueError, KeyError, TypeError):
        return None
