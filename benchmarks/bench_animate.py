#!/usr/bin/env python
"""`unimate animate` wall time (cold and with a warm compilation cache) and `unimate sample`
throughput, on the bundled demo asset and the bundled default model.

  python benchmarks/bench_animate.py                  # everything below, one run
  python benchmarks/bench_animate.py --skip-sample    # only the animate timings

1. cold: a fresh process with an EMPTY compilation cache (a new $UNIMATE_CACHE with the text
   cache pre-filled, so it measures the first run of a user who has run nothing before except
   the text encoder; the text stage is timed separately anyway): `unimate animate` of the
   bundled GLB, 60 frames, 50 steps, CFG; the command's own stage split is printed.
2. warm: the same command again in a new process: the persistent XLA cache skips compiling.
3. sample: `unimate sample` of 64 pairs (the demo asset and the chicken, 4 prompts, seeds)
   at batch 16 in one process; clips/s as the command reports it (compiles included once).
Also prints this machine's dense f32 matmul rate, for comparing runs across machines.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
ASSET = ROOT / "unimate_jax" / "assets" / "demo_quadruped.glb"
CHICKEN = ROOT / "unimate_jax" / "assets" / "truebones_chicken" / "Chicken_Walk.bvh"
UNIMATE = [sys.executable, "-m", "unimate_jax.cli"]


def run(args, env) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(UNIMATE + [str(a) for a in args], capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    if out.returncode:
        sys.exit(f"command failed ({out.returncode}): {' '.join(map(str, args))}\n{out.stderr}")
    return dt, out.stdout


def stage_split(stdout: str) -> dict:
    line = next(l for l in stdout.splitlines() if l.startswith("time: "))
    return {k.strip(): float(v) for k, v in re.findall(r"([a-z ]+) ([0-9.]+) s", line[6:])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--skip-sample", action="store_true")
    p.add_argument("--pairs", type=int, default=64)
    args = p.parse_args()

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from common import matmul_flops_per_s

    rate = max(matmul_flops_per_s(sizes=(2048,)).values())
    print(f"dense f32 matmul (2048^3, jit): {rate / 1e9:.1f} GFLOP/s")
    results = {"matmul_flops_per_s": rate}
    work = pathlib.Path(tempfile.mkdtemp(prefix="bench_animate_"))
    try:
        env = dict(os.environ, UNIMATE_CACHE=str(work / "cache"))
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        # Fill the text cache (prompt + joint names) so "cold" measures the model, not MiniLM.
        prompt = "a fox walks forward"
        run(["animate", "--asset", ASSET, "--prompt", prompt, "--out", work / "warmup.glb",
             "--steps", "1"], env)
        shutil.rmtree(work / "cache" / "xla", ignore_errors=True)
        cmd = ["animate", "--asset", ASSET, "--prompt", prompt, "--out", work / "out.glb"]
        for name in ("cold", "warm"):
            wall, stdout = run(cmd, env)
            split = stage_split(stdout)
            results[name] = {"wall_s": wall, **split}
            print(f"{name}: {wall:.2f} s wall (process start to exit); stages: "
                  + ", ".join(f"{k} {v:.2f} s" for k, v in split.items()))
        if not args.skip_sample:
            prompts = ["walks forward", "stands still", "jumps", "turns to the left"]
            pairs = work / "pairs.jsonl"
            with open(pairs, "w") as f:
                for k in range(args.pairs):
                    asset = ASSET if k % 2 == 0 else CHICKEN
                    f.write(json.dumps({"asset": str(asset), "prompt": prompts[k % 4], "seed": k}) + "\n")
            wall, stdout = run(["sample", "--pairs", pairs, "--out", work / "samples",
                                "--batch-size", "16"], env)
            m = re.search(r"sampled (\d+) clips in ([0-9.]+) s: ([0-9.]+) clips/s", stdout)
            results["sample"] = {"clips": int(m.group(1)), "seconds": float(m.group(2)),
                                 "clips_per_s": float(m.group(3)), "wall_s": wall}
            print(f"sample: {m.group(1)} clips at batch 16 in {m.group(2)} s -> {m.group(3)} clips/s "
                  f"({wall:.1f} s wall with start-up)")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
