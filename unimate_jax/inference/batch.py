"""Batch sampling from a list of (asset, prompt, seed, frames) pairs: the library side of
`unimate sample`, which the evaluation protocol calls too.

    pairs = read_pairs("pairs.jsonl")               # one JSON object per line
    report = sample_pairs(animator, pairs, "clips/", batch_size=16)

Clip k of the list is written to `output_path(out, k, asset)` (`00007_fox.glb`); clips whose
file exists are skipped, so an interrupted run resumes. The rest is ordered by (joint bucket,
frames, line) and sampled `batch_size` clips per `Animator.generate` call, so every call is one
compiled sampler; each batch is written (and reported) as soon as it is sampled.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from tqdm import tqdm

from unimate_jax import io
from unimate_jax.errors import UnimateError
from unimate_jax.inference.request import Request
from unimate_jax.metrics.foot_contact import mean_foot_contact


class PairsError(UnimateError):
    """A pairs file or asset path that cannot be sampled (missing, not JSON, bad fields)."""


@dataclasses.dataclass(frozen=True)
class Pair:
    """One clip to sample: the asset's path, the prompt, the seed, the frame count (None: the
    model's) and the line of the pairs file it came from (0: not from a file)."""

    asset: str
    prompt: str
    seed: int = 0
    frames: int | None = None
    line: int = 0


@dataclasses.dataclass(frozen=True)
class SampleReport:
    """What `sample_pairs` did: clips sampled and skipped (their file existed), the seconds of
    the sampling loop, and the `post.FootLockReport`s of the clips that had contact joints."""

    sampled: int
    skipped: int
    seconds: float
    foot_lock: list


def check_asset(path) -> Path:
    """`path` as a Path, or PairsError unless it is an existing file of a type we read."""
    p = Path(path)
    if p.suffix.lower() not in io.SUFFIXES:
        raise PairsError(f"{path}: unsupported asset type {p.suffix or '(none)'!r}; "
                         f"expected one of {', '.join(io.SUFFIXES)}")
    if not p.is_file():
        raise PairsError(f"asset not found: {path}")
    return p


def read_pairs(path) -> list[Pair]:
    """The pairs of a JSONL file: lines of {"asset": str, "prompt": str, "seed": int = 0,
    "frames": int = None}; blank lines are skipped, relative asset paths are read from the
    file's folder. Errors name path:line."""
    path = Path(path)
    if not path.is_file():
        raise PairsError(f"pairs file not found: {path}")
    pairs = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            raise PairsError(f"{path}:{n}: not JSON ({e.msg})") from None
        if not isinstance(row, dict) or "asset" not in row or "prompt" not in row:
            raise PairsError(f"{path}:{n}: expected an object with 'asset' and 'prompt'")
        asset = Path(row["asset"])
        if not asset.is_absolute():
            asset = path.parent / asset
        try:
            seed, frames = int(row.get("seed", 0)), row.get("frames")
            frames = None if frames is None else int(frames)
        except (TypeError, ValueError):
            raise PairsError(f"{path}:{n}: seed and frames must be integers") from None
        pairs.append(Pair(str(check_asset(str(asset))), row["prompt"], seed, frames, n))
    if not pairs:
        raise PairsError(f"{path} holds no pairs")
    return pairs


def output_path(out: Path, index: int, asset: str) -> Path:
    """`OUT/<index:05d>_<asset stem>.bvh` for a BVH asset, `.glb` for every other type."""
    src = Path(asset)
    suffix = ".bvh" if src.suffix.lower() == ".bvh" else ".glb"
    return Path(out) / f"{index:05d}_{src.stem}{suffix}"


def print_foot_lock(reports, labels, rigs=None, noted: set | None = None, write=print) -> None:
    """One line per clip, `foot lock LABEL: <FootLockReport.summary>`; a rig where foot locking
    cannot apply (no contact joints, a flat rest pose) gets one `note:` line on stderr instead.

    reports: `Animator.last_foot_lock` (empty: foot locking off, nothing printed); labels: one per
    clip (the output file names); rigs: the rig name of each clip (default: all of one rig);
    noted: rigs already noted (updated), so a note is printed once per rig across calls."""
    if not reports:
        return
    rigs = list(rigs) if rigs is not None else [None] * len(reports)
    noted = set() if noted is None else noted
    for report, label, rig in zip(reports, labels, rigs):
        if report.before is None:
            if rig not in noted:
                noted.add(rig)
                where = f" {rig}" if rig else ""
                print(f"note: --foot-lock{where}: nothing to lock, {report.reason}; clips left as "
                      "generated", file=sys.stderr)
            continue
        write(f"foot lock {label}: {report.summary()}")


def sample_pairs(animator, pairs, out, *, batch_size: int = 16, steps: int | None = None,
                 cfg: float | None = None, write=print) -> SampleReport:
    """Samples every pair whose output file is missing into the folder `out` (created).

    Args:
      animator: an `Animator`, or a function of no arguments that returns one (called only
        when some clip is missing, so a finished run loads no model).
      pairs: `Pair`s; pair k is written to `output_path(out, k, pair.asset)`.
      batch_size: clips per `Animator.generate` call.
      steps, cfg: Euler steps and CFG scale (None: the model's).
      write: where the progress lines go (the per-clip foot lock lines of the default `print`
        go above the progress bar).
    Returns:
      SampleReport. Every frame count is checked before the first clip is sampled.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    todo = [(output_path(out, k, pr.asset), pr) for k, pr in enumerate(pairs)]
    todo = [(path, pr) for path, pr in todo if not path.exists()]
    skipped = len(pairs) - len(todo)
    write(f"{len(pairs)} pairs, {skipped} already done, {len(todo)} to sample")
    if not todo:
        return SampleReport(0, skipped, 0.0, [])
    if not hasattr(animator, "generate"):
        animator = animator()
    for _, pr in todo:  # every frame count is checked before the first clip is sampled
        animator.check_frames(pr.frames)
    assets, rigs = {}, {}
    for _, pr in todo:
        if pr.asset not in rigs:
            assets[pr.asset] = asset, _ = io.load_source(Path(pr.asset))
            rigs[pr.asset] = animator.prepare(asset)
    # Order by (bucket, frames) so each chunk of batch_size is one sampler call.
    todo.sort(key=lambda item: (rigs[item[1].asset].bucket, item[1].frames or 0, item[1].line))
    clip_write = tqdm.write if write is print else write
    bar = tqdm(total=len(todo), unit="clip", desc="sample")
    t0 = time.perf_counter()
    done, noted, locked = 0, set(), []
    for start in range(0, len(todo), batch_size):  # write (and report) every batch
        part = todo[start:start + batch_size]
        reqs = [Request(rigs[pr.asset], pr.prompt, pr.seed, 0, animator.check_frames(pr.frames))
                for _, pr in part]
        clips = animator.generate(reqs, steps=steps, cfg=cfg, batch_size=batch_size)
        print_foot_lock(animator.last_foot_lock, [path.name for path, _ in part],
                        [Path(pr.asset).name for _, pr in part], noted, write=clip_write)
        locked += [r for r in animator.last_foot_lock if r.before is not None]
        for (path, pr), clip in zip(part, clips):
            asset, source_file = assets[pr.asset]
            io.save_like(path, clip, asset, source_file, name="unimate")
        done += len(part)
        bar.update(len(part))
    bar.close()
    dt = time.perf_counter() - t0
    write(f"sampled {done} clips in {dt:.1f} s: {done / dt:.2f} clips/s "
          f"(batch {batch_size}); outputs in {out}")
    if locked:
        before = mean_foot_contact([r.before for r in locked])
        after = mean_foot_contact([r.after for r in locked])
        write(f"foot lock: {len(locked)} clips with contact joints, "
              f"{sum(r.segments for r in locked)} segments, mean skate {before.skate:.3f} -> "
              f"{after.skate:.3f}, slide {before.slide:.4f} -> {after.slide:.4f} L, "
              f"{sum(r.seconds for r in locked):.2f} s")
    return SampleReport(done, skipped, dt, locked)
