#!/usr/bin/env python
"""Seam ratios of long clips and chains on the bundled default model, over several seeds and
prompts, for each way of joining (issue 33, item 5).

  python benchmarks/bench_seams.py                      # both blends, default cases
  python benchmarks/bench_seams.py --variants damped --samples 2 --json out.json

For every case (a 180-frame clip of one prompt in 4 chained windows of 60, `apps.animate_long`;
a three-prompt `--chain`, `apps.chain`) and every blend variant, `--samples` clips (sample k
starts from the noise of (seed + window, k): independent seeds, batched into one sampler call
per window) are measured with `apps.join_report` at every seam: the velocity jump against the
clip's median frame-to-frame change, the ratio `unimate animate` prints. Variants:

  linear     the default blend: the offsets at the join continue linearly under a cosine fade;
  damped     `blend_join(damped=True)` (`expansion.DAMPED_BLEND = True`): the velocity part of
             the offsets decays after the first two generated frames;
  none       no blend (`--blend 0`): the model's frames as they are;
  blend=N    the default blend over N frames (`--blend N`);
  overlap=N  at least N held frames at each seam (`--overlap N`), the default blend.

The `note:` line of a rough seam suggests --overlap, --blend and another --seed; the last three
variants and the samples (other seeds) measure what those do.

Printed: per case and variant, every seam ratio, their median and max, and how many are above
`apps.JOIN_BAR` (the seams `unimate animate` adds a `note:` line for). Also: `held`, the
roughest change over the last 3 held frames before each seam (ratio to the median): a seam
cannot be smoother than the held motion it continues when that ends in a spike; `after`, the
largest change in the 10 frames from each seam on (ratio to the median: where a blend moves the
change to).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
FOX = ROOT / "unimate_jax" / "assets" / "demo_quadruped.glb"
CHICKEN = ROOT.parent / "shared" / "data" / "truebones_chicken" / "Chicken_Walk.bvh"

CASES = {  # name -> (asset, "long" (180 frames) or "chain", prompts)
    "fox long 180 'a fox runs'": (FOX, "long", ["a fox runs"]),
    "fox long 180 'walks forward'": (FOX, "long", ["walks forward"]),
    "fox chain walks/turns left/jumps": (FOX, "chain", ["walks forward", "turns left", "jumps"]),
    "chicken long 180 'a chicken walks forward'": (CHICKEN, "long", ["a chicken walks forward"]),
}


def held_roughness(clip, joins, median) -> list[float]:
    from unimate_jax import kinematics

    pos = kinematics.world_positions(clip)
    v = np.diff(pos, axis=0)
    change = np.linalg.norm(np.diff(v, axis=0), axis=-1).mean(axis=-1)  # c_t at t = 1 .. T-2
    return [float(change[b - 4:b - 2].max() / median) for b in joins]  # c_{b-3} .. c_{b-2}


def run_case(animator, asset, kind, prompts, variant, samples, seed, steps):
    from unimate_jax import applications as apps
    from unimate_jax.applications import expansion

    expansion.DAMPED_BLEND = variant == "damped"
    blend = 0 if variant == "none" else None
    overlap = None
    if variant.startswith("blend="):
        blend = int(variant.split("=")[1])
    if variant.startswith("overlap="):
        overlap = int(variant.split("=")[1])
    rig = animator.prepare(asset)
    if kind == "long":
        plan = apps.long_plan(animator, rig, prompts, 180, overlap=overlap, blend=blend, seed=seed,
                              samples=samples)
        clips, joins = plan.run(animator, steps), plan.joins
    else:
        clips = apps.chain(animator, rig, prompts, overlap=overlap, blend=blend, seed=seed,
                           samples=samples, steps=steps)
        k = apps.default_overlap(animator.window) if overlap is None else overlap
        joins = apps.join_frames(len(prompts), animator.window, k)
    ratios, held, after = [], [], []
    for c in clips:
        r = apps.join_report(c, joins, window=10)
        ratios.append(r["ratios"])
        held.append(held_roughness(c, joins, r["median"]))
        after.append([w / r["median"] for w in r["window_max"]])
    return ratios, held, after


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", default=["linear", "damped"],
                    help="linear, damped, none, blend=N, overlap=N (module docstring)")
    ap.add_argument("--cases", nargs="+", help="substrings of the case names (default all)")
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--json", help="write the numbers here")
    args = ap.parse_args()

    from unimate_jax import applications as apps
    from unimate_jax.inference import Animator

    animator = Animator.load()
    out = {}
    for name, (asset, kind, prompts) in CASES.items():
        if args.cases and not any(c in name for c in args.cases):
            continue
        if not pathlib.Path(asset).exists():
            print(f"skip {name}: {asset} missing")
            continue
        for variant in args.variants:
            t0 = time.perf_counter()
            ratios, held, after = run_case(animator, asset, kind, prompts, variant, args.samples,
                                    args.seed, args.steps)
            flat = [x for r in ratios for x in r]
            over = sum(x > apps.JOIN_BAR for x in flat)
            out[f"{name} / {variant}"] = {"ratios": ratios, "held": held, "after": after}
            print(f"{name} / {variant}: seams {' | '.join(', '.join(f'{x:.2f}' for x in r) for r in ratios)}"
                  f"; median {statistics.median(flat):.2f}, max {max(flat):.2f}, "
                  f"{over}/{len(flat)} above JOIN_BAR; held (last frames before each seam) "
                  f"median {statistics.median([x for h in held for x in h]):.2f}; largest change "
                  f"in the 10 frames after a seam median "
                  f"{statistics.median([x for a in after for x in a]):.2f}, max "
                  f"{max(x for a in after for x in a):.2f}; "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
