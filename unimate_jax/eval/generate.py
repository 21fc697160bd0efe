"""Generation (step 2 of the protocol): every (rig, prompt) of a split, `samples` clips each.

Sample k uses seed `split seed + k` (the Truebones split: 10, 11, ...). The pairs go to
`OUT/pairs.jsonl` and through the library side of `unimate sample`
(`inference.batch.sample_pairs`) into `OUT/clips/`, which skips the clips already made (the
clip and its sidecar key are there), so an interrupted evaluation resumes. `OUT/manifest.json` records what the clips were made with, and
a different setup in the same folder is refused.
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Sequence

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


def _manifest(split: Split, pairs: Sequence[EvalPair], checkpoint, steps, cfg) -> dict:
    rows = [p.row for p in pairs]
    digest = hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()[:16]
    return {"split": split.name, "kind": split.kind, "seed": split.seed, "pairs": len(rows),
            "pairs_sha256": digest, "checkpoint": checkpoint_identity(checkpoint),
            "steps": steps, "cfg": cfg}


def check_manifest(out: Path, manifest: dict) -> None:
    """Refuses an output folder whose clips were made with another setup; writes the manifest."""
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


def generate(split: Split, pairs: Sequence[EvalPair], out, *, checkpoint=None, steps=None, cfg=None,
             batch_size: int = 16) -> list[Path]:
    """Writes OUT/pairs.jsonl and samples it into OUT/clips with `inference.batch.sample_pairs`
    (clips already made are kept, and no model is loaded when every clip is); returns the clip
    path of every pair. OUT/sampling.json adds up the clips sampled and the seconds it took
    (model load and compiles included) over every run that wrote to OUT (`sampling_cost`)."""
    out = Path(out)
    check_manifest(out, _manifest(split, pairs, checkpoint, steps, cfg))
    pairs_file = out / "pairs.jsonl"
    atomic_write_text(pairs_file, "".join(json.dumps(p.row) + "\n" for p in pairs))
    clips = out / "clips"
    paths = [clip_path(clips, k, p.row["asset"]) for k, p in enumerate(pairs)]
    t0 = time.perf_counter()
    # Read back from the file, as `unimate sample --pairs` reads it: the same checks and order.
    report = batch.sample_pairs(lambda: load_animator(checkpoint), batch.read_pairs(pairs_file), clips,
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
    # Imported here: they import JAX, which an evaluation whose clips all exist never needs.
    from unimate_jax.inference.animator import Animator
    from unimate_jax.train.export import resolve

    return Animator(resolve(checkpoint))


def sampling_cost(out) -> dict | None:
    """{"clips", "seconds"} that batch sampling spent on OUT's clips (model load and compiles
    included) over every run, or None before the first."""
    try:
        cost = json.loads((Path(out) / "sampling.json").read_text())
        return {"clips": int(cost["clips"]), "seconds": float(cost["seconds"])}
    except (OSError, ValueError, KeyError, TypeError):
        return None
