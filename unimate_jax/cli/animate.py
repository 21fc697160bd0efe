"""`unimate animate`: one rig and one or more prompts -> clips in the asset's own format.

Arguments and paths are checked before JAX loads (`common.load_animator`), so bad input fails
fast with one `error:` line. The keyframe and chain options are `cli.applications`'.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

from unimate_jax import io
from unimate_jax.cli import applications, common
from unimate_jax.preview import render_preview


def main(argv=None) -> int:
    """`unimate animate --asset A --prompt P --out F [options]`."""
    p = argparse.ArgumentParser(prog="unimate animate", description=(
        "Animate a rigged asset from a text prompt. GLB/glTF in -> GLB out (meshes, materials, "
        "skin and node names kept, one animation added); BVH in -> BVH out (joint names, "
        "hierarchy, offsets and channel layout kept); FBX in (needs the assimp command line) "
        "-> GLB out."))
    p.add_argument("--asset", required=True, help="the rig: .glb, .gltf, .bvh or .fbx")
    p.add_argument("--prompt", required=True, action="append",
                   help="what the rig should do, e.g. 'walks forward' (repeatable: one clip per prompt)")
    p.add_argument("--out", required=True, help="output file (.glb or .bvh); several clips get _0.._N-1")
    p.add_argument("--frames", type=common.positive(int),
                   help="clip length at 30 fps (default: the model's, 60); longer clips are "
                        "chained windows of the model's length under the same prompt, e.g. 180 "
                        "frames: 4 windows of 60 (--single-window: one long window)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--samples", type=common.positive(int), default=1, help="clips per prompt")
    p.add_argument("--preview", help="also render a preview .gif (or .mp4 with ffmpeg)")
    common.common_args(p)
    applications.add_animate_args(p)  # --keyframes-from/--at/--clip, --chain/--overlap/--blend,
    # --single-window, --quiet
    args = p.parse_args(argv)
    applications.check_animate_args(args)

    src = common.check_input(args.asset)
    out = common.check_output(pathlib.Path(args.out))
    if out.suffix.lower() == ".bvh" and src.suffix.lower() != ".bvh":
        print(f"note: writing a BVH of the skeleton only (the mesh of {src.name} is not in it)",
              file=sys.stderr)
    n = applications.animate_outputs(args)
    paths = common.output_paths(out, n)
    previews = common.check_preview(args.preview, n)  # suffix, folder, ffmpeg for .mp4

    if common.is_converted(args.checkpoint):
        return animate_converted(args, src, paths, previews)
    timings = {}
    t0 = time.perf_counter()
    asset, source_file = io.load_source(src)
    keyframes = applications.prepare_keyframes(args, asset) if args.keyframes_from else None
    timings["load asset"] = time.perf_counter() - t0
    animator, timings["imports"], timings["checkpoint"] = common.load_animator(args)
    applications.set_progress(animator, args, t0)
    long = applications.needs_windows(animator, args)
    if (args.overlap is not None or args.blend is not None) and not (args.chain or long
                                                                     or keyframes):
        raise common.CommandError("--overlap and --blend need --chain, --keyframes-from or "
                                  f"--frames beyond the model's {animator.window}")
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
    if args.chain or keyframes or long:
        clips = applications.animate_clips(animator, rig, args, keyframes)
    else:
        clips = animator.animate(rig, args.prompt, frames=args.frames, seed=args.seed,
                                 steps=args.steps, cfg=args.cfg, samples=args.samples)
    common.sampling_times(animator, timings)
    common.print_foot_lock(animator.last_foot_lock, [p.name for p in paths])
    t1 = time.perf_counter()
    for clip, path in zip(clips, paths):
        io.save_like(path, clip, asset, source_file, name=clip.name or "unimate",
                     replace=args.replace_animations)
    timings["write"] = time.perf_counter() - t1
    if previews:
        t1 = time.perf_counter()
        prompts = applications.animate_titles(args)
        for clip, path, prompt in zip(clips, previews, prompts):
            render_preview(path, clip, asset if len(asset.vertices) else None, title=prompt)
        timings["preview"] = time.perf_counter() - t1
    common.print_times(timings, t0)
    for path in paths:
        print(f"wrote {path}")
    for path in previews:
        print(f"wrote {path}")
    return 0


def animate_converted(args, src, paths, previews) -> int:
    """`unimate animate` with a converted released model (`official.released`; long clips and
    --chain in 60-frame windows, `applications.converted`)."""
    if args.single_window:
        raise common.CommandError("--single-window is not supported for converted models (they "
                                  "generate 60-frame windows; longer clips chain them)")
    frames = 60 if args.frames is None else args.frames
    long = args.chain or frames > 60
    if (args.overlap is not None or args.blend is not None) and not long:
        raise common.CommandError("--overlap and --blend need --chain or --frames beyond the "
                                  "released models' 60")
    if args.chain and args.frames not in (None, 60):
        raise common.CommandError("--frames with --chain: each segment of a converted model is "
                                  "one 60-frame window")
    if args.keyframes_from and frames != 60:
        raise common.CommandError("--keyframes-from with a converted model holds frames of its "
                                  "60-frame window; --frames must be 60")
    common.check_official_args(args, frames=frames)
    timings = {}
    t0 = time.perf_counter()
    asset, source_file = io.load_source(src)
    keyframes = applications.prepare_keyframes(args, asset) if args.keyframes_from else None
    if keyframes is not None and max(keyframes[0]) >= 60:
        raise common.CommandError(f"--at {args.at}: the released models generate 60 frames (0..59)")
    if keyframes is not None and keyframes[1] != applications.REST \
            and max(keyframes[0]) >= keyframes[1].num_frames - 1:
        raise common.CommandError(f"--at {args.at}: {args.keyframes_from} has "
                                  f"{keyframes[1].num_frames} poses, i.e. feature frames "
                                  f"0..{keyframes[1].num_frames - 2} (F poses give F - 1)")
    fps = asset.animations[0].fps if asset.animations else 30.0
    timings["load asset"] = time.perf_counter() - t0
    animator, timings["imports"], timings["checkpoint"] = common.load_official(
        args, [(asset.skeleton, fps)])
    applications.set_progress(animator, args, t0)   # the same progress lines as the bundled model
    t1 = time.perf_counter()
    prepared = animator.prepare(asset)
    timings["rig"] = time.perf_counter() - t1
    rig = prepared.rig
    print(f"asset: {src} ({rig.num_joints} joints in {animator.slots} slots, "
          f"{len(asset.vertices)} vertices)")
    print("facing pair: " + ("none (no facing alignment, the official sentinel)" if rig.face[0] < 0
                             else f"{rig.names[rig.face[0]]!r} / {rig.names[rig.face[1]]!r}"))
    print(f"checkpoint: {args.checkpoint} (converted {animator.model.family}, normalization "
          f"{animator.normalization}, solver {animator.solver})")
    if keyframes is not None:
        # The official replacement-style Euler: whole frames of the source held (frame k of the
        # source's 60-frame window at frame k of the clip).
        at, source = keyframes
        motion = animator.rest_motion(prepared) if source == applications.REST else source
        known = animator.known_features(prepared, motion, 0)
        clips = animator.generate(animator.family.held_requests(
            prepared, args.prompt, known, animator.frame_mask(at), seed=args.seed,
            samples=args.samples), steps=args.steps, cfg=args.cfg)
        print(f"keyframes: frames {list(at)} of {args.keyframes_from} held")
    elif long:
        from unimate_jax.applications import converted
        from unimate_jax.applications.windows import describe_windows, window_starts

        k, m = converted.check_overlap(args.overlap, args.blend)
        if args.chain:
            starts = converted.chain_starts(len(args.prompt), k)
            clips = converted.chain(animator, prepared, args.prompt, overlap=k, blend=m,
                                    seed=args.seed, samples=args.samples, steps=args.steps,
                                    cfg=args.cfg)
        else:
            starts = window_starts(frames, 60, k)
            clips = converted.animate_long(animator, prepared, args.prompt, frames, overlap=k,
                                           blend=m, seed=args.seed, samples=args.samples,
                                           steps=args.steps, cfg=args.cfg)
        print(describe_windows(clips[0].num_frames, 60, starts, m)
              + ("; every window after the first runs the official replacement-style Euler"
                 if len(starts) > 1 else ""))
    else:
        clips = animator.animate(prepared, args.prompt, seed=args.seed, steps=args.steps,
                                 cfg=args.cfg, samples=args.samples)
        if frames < 60:   # the released models generate 60 frames: the clip's first `frames`
            clips = [c.replace(rotations=c.rotations[:frames],
                               root_positions=c.root_positions[:frames]) for c in clips]
    common.official_times(animator, timings)
    evaluations = [n for n in animator.last_evaluations if n is not None]
    if evaluations:
        print(f"solver: {animator.family.solver}, {sum(evaluations)} velocity evaluations in "
              f"{len(evaluations)} sampler call" + ("s" if len(evaluations) > 1 else ""))
    common.print_foot_lock(animator.last_foot_lock, [p.name for p in paths])
    t1 = time.perf_counter()
    for clip, path in zip(clips, paths):
        io.save_like(path, clip, asset, source_file, name=clip.name or "unimate",
                     replace=args.replace_animations)
    timings["write"] = time.perf_counter() - t1
    if previews:
        for clip, path, prompt in zip(clips, previews, applications.animate_titles(args)):
            render_preview(path, clip, asset if len(asset.vertices) else None, title=prompt)
    common.print_times(timings, t0)
    for path in list(paths) + list(previews):
        print(f"wrote {path}")
    return 0
