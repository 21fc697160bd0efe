#!/usr/bin/env python
"""BVH load time of the bundled Truebones clips (the reader's bulk MOTION parsing).

  python benchmarks/bench_io.py [--repeats 5]

Prints the median wall time of `io.load_bvh` per bundled clip. It was a test assertion
(< 0.5 s) once; a wall-clock limit belongs here, where the machine is known, not in the tests.
"""
from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
CLIPS = ROOT / "unimate_jax" / "assets" / "truebones_chicken"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    from unimate_jax.io.bvh import load_bvh

    for path in sorted(CLIPS.glob("*.bvh")):
        times = []
        for _ in range(max(1, args.repeats)):
            t0 = time.perf_counter()
            anim = load_bvh(path)
            times.append(time.perf_counter() - t0)
        print(f"{path.name}: {path.stat().st_size / 1e3:.0f} KB, {anim.skeleton.num_joints} joints, "
              f"{anim.num_frames} frames: load_bvh median {statistics.median(times) * 1e3:.1f} ms "
              f"over {len(times)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
