#!/usr/bin/env python
"""Latency of one motion edit and one in-betweening call on the bundled default model, plus the
held-pose errors and the chain-join continuity those applications promise.

  python benchmarks/bench_applications.py               # everything, one process
  python benchmarks/bench_applications.py --repeats 3 --skip-chain

On the bundled Truebones chicken walk (41 joints, its own rig), 60 frames, 50 Euler steps, CFG 3:
1. edit: `applications.edit(..., joints="upper_body", prompt="flaps its wings")`, one clip;
2. in-betweening: `applications.inbetween(..., at=[0, 59], prompt="walks forward")`, one clip;
3. reference: a plain `Animator.animate` of the same shape (the known values cost nothing in
   the sampler: they are a `where` per step);
each timed `--repeats` times after one warm-up call that compiles (or loads from the persistent
cache) the known-values sampler; the median wall time is reported with the Animator's stage
split (text, sample, decode) and the host-side planning (motion features of the held poses).
4. chain: three prompts chained with the default overlap (10 frames) on the chicken and on the
   bundled demo quadruped GLB, raw (blend 0) and with the default join blend (10 frames): the
   joint-velocity jump at each join against the clip's median frame-to-frame change
   (`applications.join_report`).
The dense f32 matmul rate is printed too, to compare runs across machines (a busy CPU shows as
a low rate).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
CHICKEN = ROOT / "unimate_jax" / "assets" / "truebones_chicken" / "Chicken_Walk.bvh"
DEMO = ROOT / "unimate_jax" / "assets" / "demo_quadruped.glb"


def timed(fn, repeats: int) -> tuple[float, list[float], object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--skip-chain", action="store_true")
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args()

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from common import matmul_flops_per_s

    from unimate_jax import applications as apps
    from unimate_jax import io
    from unimate_jax.inference import Animator

    rate = max(matmul_flops_per_s(sizes=(2048,)).values())
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"dense f32 matmul (2048^3, jit): {rate / 1e9:.1f} GFLOP/s; load average {load:.2f} "
          f"on {os.cpu_count()} cores")
    results: dict = {"matmul_flops_per_s": rate, "load_average": load}
    t0 = time.perf_counter()
    animator = Animator.load()
    results["load_model_s"] = time.perf_counter() - t0
    walk = io.load_bvh(CHICKEN)
    rig = animator.prepare(CHICKEN)
    frames = int(animator.config.model.num_frames)
    print(f"model: {animator.model_file.source} ({animator.model_file.param_count:,} params); "
          f"rig: {CHICKEN.name}, {rig.num_joints} joints, bucket {rig.bucket}; {frames} frames, "
          f"{animator.config.sampling.num_steps} steps")

    cases = {
        "edit": lambda: apps.edit_plan(animator, rig, walk, "upper_body", "flaps its wings",
                                       frames=frames),
        "inbetween": lambda: apps.inbetween_plan(animator, rig, "walks forward", walk, [0, frames - 1]),
    }
    for name, make in cases.items():
        t_first = time.perf_counter()
        plan = make()
        plan.run(animator)  # warm-up: compiles or loads the known-values sampler
        first = time.perf_counter() - t_first
        compile_s = animator.timings.get("compile", 0.0)
        plan_s, _, plan = timed(make, 3)

        def call():
            return make().run(animator)

        med, times, clips = timed(call, args.repeats)
        errors = plan.errors(clips)[0]
        split = {k: round(v, 3) for k, v in animator.timings.items()}
        results[name] = {"median_s": med, "times_s": times, "first_call_s": first,
                         "first_call_compile_s": compile_s, "plan_s": plan_s, "stages_s": split,
                         "held_entries": int(plan.mask.sum()), "held_errors": errors}
        print(f"{name}: {med:.2f} s per call (median of {args.repeats}; first call {first:.2f} s "
              f"with {compile_s:.2f} s compile/cache load); planning {plan_s * 1e3:.0f} ms; "
              "stages " + ", ".join(f"{k} {v:.2f} s" for k, v in split.items()))
        print(f"  held {int(plan.mask.sum())} (frame, joint) entries: max rotation error "
              f"{errors['rotation']:.1e} rad, joint positions {errors['position']:.1e} "
              f"({errors['position_rel']:.1e} of the rig's size), root {errors['root']:.1e}")

    animator.animate(rig, "walks forward", steps=None)  # compile the plain variant
    med, times, _ = timed(lambda: animator.animate(rig, "walks forward"), args.repeats)
    results["plain_animate"] = {"median_s": med, "times_s": times}
    print(f"plain animate (same shape, no known values): {med:.2f} s per call")

    if not args.skip_chain:
        prompts = ["walks forward", "turns to the left", "jumps"]
        k = apps.default_overlap(frames)
        joins = apps.join_frames(len(prompts), frames, k)
        results["chain"] = {"prompts": prompts, "overlap": k, "joins": joins}
        for asset in (CHICKEN, DEMO):
            chain_rig = animator.prepare(asset)
            for label, blend in (("raw", 0), ("blended", None)):
                t1 = time.perf_counter()
                clip, = apps.chain(animator, chain_rig, prompts, blend=blend)
                wall = time.perf_counter() - t1
                report = apps.join_report(clip, joins, window=k)
                results["chain"][f"{asset.stem} {label}"] = {"frames": clip.num_frames, "wall_s": wall,
                                                             **report}
                print(f"chain on {asset.name} ({len(prompts)} prompts, {clip.num_frames} frames, "
                      f"overlap {k}, {label}): {wall:.1f} s; joins at {joins}: jump "
                      + ", ".join(f"{j:.3g}" for j in report["jumps"])
                      + f" vs median frame-to-frame change {report['median']:.3g} (ratios "
                      + ", ".join(f"{r:.2f}" for r in report["ratios"]) + "); largest change in "
                      f"the {k} frames after each join "
                      + ", ".join(f"{x:.3g}" for x in report["window_max"])
                      + f" (clip's 90th percentile {report['p90']:.3g})")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
