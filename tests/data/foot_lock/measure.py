"""Foot locking on the bundled default model's own walks (docs/applications.md, foot locking).

Generates "walks forward" on the demo fox, the bundled chicken and a zoo biped (seed 0, 2
samples, 60 frames, grounded as `unimate animate` does), locks each clip, and prints per clip:
the feet found, contact segments, Skate and Slide before -> after (`FootLockReport`), the largest
bone-length change and whether every frame outside the segments' blends is bit-identical.
`--save DIR` also writes the fox's first sample without locking as DIR/fox_walk.bvh (the test
clip of tests/test_foot_lock.py).

    python tests/data/foot_lock/measure.py [--save tests/data/foot_lock]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--save", type=Path, default=None)
    args = p.parse_args(argv)
    from unimate_jax import io, kinematics
    from unimate_jax.data import zoo
    from unimate_jax.inference.animator import Animator
    from unimate_jax.names import standardize
    from unimate_jax.post import lock_and_measure

    animator = Animator.load()
    rigs = {"demo fox": ROOT / "unimate_jax/assets/demo_quadruped.glb",
            "chicken": ROOT / "unimate_jax/assets/truebones_chicken/Chicken_Walk.bvh",
            "zoo biped": zoo.make_rig("biped", np.random.default_rng(0)).skeleton}
    print("| rig | sample | feet (of them named) | segments | Skate before -> after | change | "
          "Slide (L) before -> after | bone length change (L) | outside segments |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, asset in rigs.items():
        # Generated and grounded once; locked here in the asset's frame (y up for all three; the
        # thresholds are in L, so this is the `--foot-lock` line's figure in the canonical frame).
        plain = animator.animate(asset, "walks forward", frames=60, seed=0, samples=2)
        for k, a in enumerate(plain):
            b, rep = lock_and_measure(a, standardize(a.skeleton.names))
            info = rep.infos[0]
            pa, pb = kinematics.world_positions(a), kinematics.world_positions(b)
            par = a.skeleton.parents
            bones = np.abs(np.linalg.norm(pb[:, 1:] - pb[:, par[1:]], axis=-1)
                           - np.linalg.norm(pa[:, 1:] - pa[:, par[1:]], axis=-1)).max()
            same = ~info.changed_frames
            exact = (np.array_equal(a.rotations[same], b.rotations[same])
                     and np.array_equal(a.root_positions, b.root_positions))
            named = sum(1 for j in info.contact_joints if j in _named(a))
            change = (rep.after.skate - rep.before.skate) / rep.before.skate
            print(f"| {label} | {k} | {len(info.contact_joints)} ({named}) | {rep.segments} | "
                  f"{rep.before.skate:.3f} -> {rep.after.skate:.3f} | {change:+.0%} | "
                  f"{rep.before.slide:.4f} -> {rep.after.slide:.4f} | {bones / info.root_height:.1e} | "
                  f"{'bit-identical' if exact else 'CHANGED'} ({int(same.sum())} frames) |", flush=True)
            if args.save and label == "demo fox" and k == 0:
                args.save.mkdir(parents=True, exist_ok=True)
                io.save_bvh(args.save / "fox_walk.bvh", a)
    return 0


def _named(anim):
    from unimate_jax.contact import contact_joints
    from unimate_jax.names import standardize

    return set(contact_joints(standardize(anim.skeleton.names), anim.skeleton.parents))


if __name__ == "__main__":
    sys.exit(main())
