#!/usr/bin/env python
"""Text control of a model on skeletons it never saw, per held-out family and naming style.

  python benchmarks/bench_default_model.py                       # the bundled default model
  python benchmarks/bench_default_model.py --checkpoint runs/default --samples 4

Rigs: the zoo held-out split's (`unimate_jax.eval.splits.zoo_split_rigs` of `zoo_heldout:
styles=blender+unnamed,seen=biped+quadruped+bird`: the held-out `spider` family and the seen
families biped / quadruped / bird, spelled in the held-out Blender `.L/.R` style and the unnamed
`Bone.001` style, drawn with the split's seed, which the training zoo never uses). Prompts:
"walks forward", "stands still", "jumps" (`unimate_jax.eval.control_check`). Lengths are in body
heights (`unimate_jax.metrics.control`).
Prints a Markdown table (the one in docs/animate.md) and a JSON dump.
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", help="workdir or model file (default: the bundled model)")
    p.add_argument("--samples", type=int, default=2)
    p.add_argument("--steps", type=int)
    p.add_argument("--per-family", type=int, default=1)
    args = p.parse_args()

    from unimate_jax.inference import Animator
    from unimate_jax.train.export import resolve
    from unimate_jax.eval.control_check import control_table, summarize
    from unimate_jax.eval.splits import load_split_config, zoo_split_rigs

    animator = Animator(resolve(args.checkpoint))
    split = load_split_config(f"zoo_heldout:styles=blender+unnamed,seen=biped+quadruped+bird,rigs={args.per_family}")
    rigs = zoo_split_rigs(split)
    t0 = time.perf_counter()
    rows = control_table(animator, split, samples=args.samples, steps=args.steps)
    dt = time.perf_counter() - t0
    summary = summarize(rows)
    mf = animator.model_file
    print(f"model: {mf.source} (step {mf.step}); {len(rigs)} rigs x 3 prompts x {args.samples} "
          f"samples in {dt:.0f} s")
    print()
    print("| family | naming | walk travel | stand travel | stand/walk | jump lift | stand lift "
          "| articulation (deg/frame) | worst penetration | bone error | finite |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        ratio = s["stand_travel"] / max(s["walk_travel"], 1e-9)
        print(f"| {s['family']} | {s['style']} | {s['walk_travel']:.2f} | {s['stand_travel']:.2f} | "
              f"{ratio:.2f} | {s['jump_lift']:.3f} | {s['stand_lift']:.3f} | {s['articulation']:.2f} | "
              f"{100 * s['penetration']:.1f}% | {s['bone_error']:.1e} | {s['finite']} |")
    print()
    print(json.dumps({"rows": rows, "summary": summary}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
