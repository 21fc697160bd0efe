"""`unimate animate` (one rig, a prompt -> files) and `unimate sample` (a JSONL of pairs -> files).

Both go through `unimate_jax.animate.Animator`; JAX is imported only after the arguments and
the paths have been checked, so bad input fails fast with one `error:` line. `--foot-lock` (on
every generating command, `_common_args`) turns on `Animator(foot_lock=True)` and prints one
line per clip (`print_foot_lock`).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

from unimate_jax.errors import UnimateError

INPUT_SUFFIXES = (".bvh", ".glb", ".gltf", ".fbx")
OUTPUT_SUFFIXES = (".bvh", ".glb")


class CommandError(UnimateError):
    """Bad arguments or paths of `unimate animate` / `unimate sample`."""


def _check_input(path: str) -> pathlib.Path:
    p = pathlib.Path(path)
    if p.suffix.lower() not in INPUT_SUFFIXES:
        raise CommandError(f"{path}: unsupported asset type {p.suffix or '(none)'!r}; "
                           f"expected one of {', '.join(INPUT_SUFFIXES)}")
    if not p.is_file():
        raise CommandError(f"asset not found: {path}")
    return p


def _check_writable(path: pathlib.Path, flag: str = "--out") -> pathlib.Path:
    """`path` must be a file name in an existing, writable folder."""
    parent = path.parent if str(path.parent) else pathlib.Path(".")
    if not parent.is_dir():
        raise CommandError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise CommandError(f"{flag} {path}: folder {parent} is not writable")
    if path.is_dir():
        raise CommandError(f"{flag} {path} is a folder; give a file name")
    return path


def _check_output(path: pathlib.Path) -> pathlib.Path:
    """A writable output whose suffix is one we write."""
    if path.suffix.lower() not in OUTPUT_SUFFIXES:
        raise CommandError(f"--out {path}: unsupported output type {path.suffix or '(none)'!r}; "
                           f"expected {' or '.join(OUTPUT_SUFFIXES)}")
    return _check_writable(path)


def output_paths(out: pathlib.Path, n: int) -> list[pathlib.Path]:
    """`OUT` for one clip, `OUT_0 .. OUT_{n-1}` (before the suffix) for several."""
    if n == 1:
        return [out]
    return [out.with_name(f"{out.stem}_{k}{out.suffix}") for k in range(n)]


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value
    return parse


def _common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=_positive(int), help="Euler steps (default: the model's, 50)")
    p.add_argument("--cfg", type=float, help="classifier-free guidance scale (default: the model's; "
                                             "2 for the bundled model, 3 in configs/paper.py)")
    p.add_argument("--checkpoint", help="a training workdir (its EMA params) or a model file "
                                        "(.npz from `unimate export`); default: the bundled model")
    p.add_argument("--foot-lock", "--foot_lock", action="store_true",
                   help="pin planted feet (contact joints from the joint names, DLS IK over up to "
                        "three parents; held keyframes and joints are left exact) and print skate "
                        "before -> after per clip")
    p.add_argument("--precision", choices=("float32", "bfloat16"),
                   help="compute dtype of the sampler (default: the model's, float32); bfloat16 "
                        "runs the matmuls in bf16 with float32 accumulation: faster for large "
                        "models on CPUs with AMX and on GPUs, outputs differ at bf16 rounding")
    p.add_argument("--root-trajectory", "--root_trajectory",
                   choices=("fused", "position", "velocity", "hybrid"),
                   help="how the root path is read from the sampled features (default fused: the "
                        "least-squares path of the position and velocity channels; position: the "
                        "position channel, jittery on generated clips; velocity: the integrated "
                        "velocities, which drift; hybrid: x/z integrated, y from the positions)")


def _load_animator(args):
    t0 = time.perf_counter()
    import jax  # noqa: F401  (timed here: the largest import)

    from unimate_jax.animate import Animator

    t1 = time.perf_counter()
    animator = Animator.load(args.checkpoint, foot_lock=args.foot_lock, precision=args.precision,
                             root_trajectory=args.root_trajectory)
    return animator, t1 - t0, time.perf_counter() - t1


def sampling_times(animator, timings: dict) -> None:
    """The Animator's stage times of its last call into a command's `time:` line."""
    for key in ("text", "compile", "sample", "decode"):
        timings[key] = animator.timings.get(key, 0.0)
    if "foot_lock" in animator.timings:
        timings["foot lock"] = animator.timings["foot_lock"]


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


def animate_main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="unimate animate", description=(
        "Animate a rigged asset from a text prompt. GLB/glTF in -> GLB out (meshes, materials, "
        "skin and node names kept, one animation added); BVH in -> BVH out (joint names, "
        "hierarchy, offsets and channel layout kept); FBX in (needs the assimp command line) "
        "-> GLB out."))
    p.add_argument("--asset", required=True, help="the rig: .glb, .gltf, .bvh or .fbx")
    p.add_argument("--prompt", required=True, action="append",
                   help="what the rig should do, e.g. 'walks forward' (repeatable: one clip per prompt)")
    p.add_argument("--out", required=True, help="output file (.glb or .bvh); several clips get _0.._N-1")
    p.add_argument("--frames", type=_positive(int), help="clip length at 30 fps (default: the model's, 60)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--samples", type=_positive(int), default=1, help="clips per prompt")
    p.add_argument("--preview", help="also render a preview .gif (or .mp4 with ffmpeg)")
    _common_args(p)
    from unimate_jax import applications_cli  # --keyframes-from/--at/--clip, --chain/--overlap

    applications_cli.add_animate_args(p)
    args = p.parse_args(argv)
    applications_cli.check_animate_args(args)

    src = _check_input(args.asset)
    out = _check_output(pathlib.Path(args.out))
    if out.suffix.lower() == ".bvh" and src.suffix.lower() != ".bvh":
        print(f"note: writing a BVH of the skeleton only (the mesh of {src.name} is not in it)",
              file=sys.stderr)
    n = applications_cli.animate_outputs(args)
    paths = output_paths(out, n)
    previews = []
    if args.preview:
        preview = pathlib.Path(args.preview)
        if preview.suffix.lower() not in (".gif", ".mp4"):
            raise CommandError(f"--preview {preview}: expected a .gif or .mp4 file")
        _check_writable(preview, "--preview")
        previews = output_paths(preview, n)

    from unimate_jax import io

    timings = {}
    t0 = time.perf_counter()
    asset, source_file = io.load_source(src)
    keyframes = applications_cli.prepare_keyframes(args, asset) if args.keyframes_from else None
    timings["load asset"] = time.perf_counter() - t0
    animator, timings["imports"], timings["checkpoint"] = _load_animator(args)
    mf = animator.model_file
    t1 = time.perf_counter()
    rig = animator.prepare(asset)  # names, facing pair, canonical rig, descriptors, name embeddings
    timings["rig"] = time.perf_counter() - t1
    skel = rig.skeleton
    fp = rig.facing
    pair = ("none (rest facing kept)" if fp.right is None else
            f"{skel.names[fp.right]!r} / {skel.names[fp.left]!r} ({fp.source})")
    print(f"asset: {src} ({skel.num_joints} joints, joint bucket {rig.bucket}, "
          f"{len(asset.vertices)} vertices)")
    print(f"facing pair: {pair}")
    print(f"checkpoint: {mf.source} (step {mf.step}, {mf.param_count:,} params, "
          f"{animator.config.model.dtype})")
    if args.chain or keyframes:
        clips = applications_cli.animate_clips(animator, rig, args, keyframes)
    else:
        clips = animator.animate(rig, args.prompt, frames=args.frames, seed=args.seed,
                                 steps=args.steps, cfg=args.cfg, samples=args.samples)
    sampling_times(animator, timings)
    print_foot_lock(animator.last_foot_lock, [p.name for p in paths])
    t1 = time.perf_counter()
    for clip, path in zip(clips, paths):
        io.save_like(path, clip, asset, source_file, name=clip.name or "unimate")
    timings["write"] = time.perf_counter() - t1
    if previews:
        from unimate_jax.preview import render_preview

        t1 = time.perf_counter()
        prompts = applications_cli.animate_titles(args)
        for clip, path, prompt in zip(clips, previews, prompts):
            render_preview(path, clip, asset if len(asset.vertices) else None, title=prompt)
        timings["preview"] = time.perf_counter() - t1
    total = time.perf_counter() - t0
    print("time: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()) + f"; total {total:.2f} s")
    for path in paths:
        print(f"wrote {path}")
    for path in previews:
        print(f"wrote {path}")
    return 0


def read_pairs(path: pathlib.Path) -> list[dict]:
    """Lines of {"asset": str, "prompt": str, "seed": int = 0, "frames": int = None}."""
    if not path.is_file():
        raise CommandError(f"pairs file not found: {path}")
    pairs = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            raise CommandError(f"{path}:{n}: not JSON ({e.msg})") from None
        if not isinstance(row, dict) or "asset" not in row or "prompt" not in row:
            raise CommandError(f"{path}:{n}: expected an object with 'asset' and 'prompt'")
        asset = pathlib.Path(row["asset"])
        if not asset.is_absolute():
            asset = path.parent / asset
        try:
            seed, frames = int(row.get("seed", 0)), row.get("frames")
            frames = None if frames is None else int(frames)
        except (TypeError, ValueError):
            raise CommandError(f"{path}:{n}: seed and frames must be integers") from None
        pairs.append({"asset": str(_check_input(str(asset))), "prompt": row["prompt"],
                      "seed": seed, "frames": frames, "line": n})
    if not pairs:
        raise CommandError(f"{path} holds no pairs")
    return pairs


def sample_main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="unimate sample", description=(
        "Batch sampling for evaluation: one clip per line of a JSONL file "
        '({"asset": ..., "prompt": ..., "seed": 0, "frames": 60}). Clips of one joint bucket and '
        "frame count share one compiled sampler; existing outputs are skipped, so an "
        "interrupted run resumes."))
    p.add_argument("--pairs", required=True, help="JSONL file of pairs")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--batch-size", "--batch_size", type=_positive(int), default=16,
                   help="clips per sampler call (default 16)")
    _common_args(p)
    args = p.parse_args(argv)

    pairs = read_pairs(pathlib.Path(args.pairs))
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    for k, pair in enumerate(pairs):
        src = pathlib.Path(pair["asset"])
        suffix = ".bvh" if src.suffix.lower() == ".bvh" else ".glb"
        pair["out"] = out / f"{k:05d}_{src.stem}{suffix}"
    todo = [pr for pr in pairs if not pr["out"].exists()]
    print(f"{len(pairs)} pairs, {len(pairs) - len(todo)} already done, {len(todo)} to sample")
    if not todo:
        return 0

    from tqdm import tqdm

    from unimate_jax import io
    from unimate_jax.animate import Request

    animator, _, _ = _load_animator(args)
    for pr in todo:  # every frame count is checked before the first clip is sampled
        animator.check_frames(pr["frames"])
    assets, rigs = {}, {}
    for pr in todo:
        if pr["asset"] not in rigs:
            assets[pr["asset"]] = asset, source_file = io.load_source(pathlib.Path(pr["asset"]))
            rigs[pr["asset"]] = animator.prepare(asset)
    # Order by (bucket, frames) so each chunk of --batch-size is one sampler call.
    todo.sort(key=lambda pr: (rigs[pr["asset"]].bucket, pr["frames"] or 0, pr["line"]))
    bar = tqdm(total=len(todo), unit="clip", desc="sample")
    t0 = time.perf_counter()
    done, noted, locked = 0, set(), []
    for start in range(0, len(todo), args.batch_size):  # write (and report) every batch
        part = todo[start:start + args.batch_size]
        reqs = [Request(rigs[pr["asset"]], pr["prompt"], pr["seed"], 0,
                        animator.check_frames(pr["frames"])) for pr in part]
        clips = animator.generate(reqs, steps=args.steps, cfg=args.cfg, batch_size=args.batch_size)
        print_foot_lock(animator.last_foot_lock, [pr["out"].name for pr in part],
                        [pathlib.Path(pr["asset"]).name for pr in part], noted, write=tqdm.write)
        locked += [r for r in animator.last_foot_lock if r.before is not None]
        for pr, clip in zip(part, clips):
            asset, source_file = assets[pr["asset"]]
            io.save_like(pr["out"], clip, asset, source_file, name="unimate")
        done += len(part)
        bar.update(len(part))
    bar.close()
    dt = time.perf_counter() - t0
    print(f"sampled {done} clips in {dt:.1f} s: {done / dt:.2f} clips/s "
          f"(batch {args.batch_size}); outputs in {out}")
    if locked:
        from unimate_jax.eval.foot_contact import mean_foot_contact

        before = mean_foot_contact([r.before for r in locked])
        after = mean_foot_contact([r.after for r in locked])
        print(f"foot lock: {len(locked)} clips with contact joints, {sum(r.segments for r in locked)} "
              f"segments, mean skate {before.skate:.3f} -> {after.skate:.3f}, slide {before.slide:.4f} "
              f"-> {after.slide:.4f} L, {sum(r.seconds for r in locked):.2f} s")
    return 0
