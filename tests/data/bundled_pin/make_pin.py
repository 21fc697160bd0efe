"""Writes `pin.npz`: the bundled default model's clips for fixed seeds, from the code of the
commit named in README.md beside this script. `tests/test_bundled_pin.py` checks that later code
reproduces them within 1e-5 (the one-model refactor must not change what the bundled model does).

    python tests/data/bundled_pin/make_pin.py     # run from the repository root
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT / "tests"))


def cases(animator):
    """name -> list of clips (the same calls the test makes)."""
    from unimate_jax import applications as apps

    asset = ROOT / "unimate_jax" / "assets" / "demo_quadruped.glb"
    chicken = ROOT.parent / "shared" / "data" / "truebones_chicken" / "Chicken_Walk.bvh"
    chicken = chicken if chicken.exists() else None
    rig = animator.prepare(asset)
    out = {"animate": animator.animate(rig, ["a fox walks forward", "a fox jumps"], seed=3, samples=2, steps=12)}
    walk = out["animate"][0]
    out["inbetween"] = apps.inbetween(animator, rig, "a fox turns around", walk, at=[0, 59], seed=1, steps=12)
    out["edit"] = apps.edit(animator, rig, walk, "tail", "wags its tail", seed=2, steps=12)
    out["chain"] = apps.chain(animator, rig, ["walks forward", "jumps"], seed=4, steps=12)
    out["long"] = apps.animate_long(animator, rig, "a fox trots", 90, seed=5, steps=12)
    return out


def flatten(clips_by_case) -> dict:
    arrays = {}
    for name, clips in clips_by_case.items():
        for k, c in enumerate(clips):
            arrays[f"{name}/{k}/rotations"] = np.asarray(c.rotations, np.float64)
            arrays[f"{name}/{k}/root_positions"] = np.asarray(c.root_positions, np.float64)
    return arrays


if __name__ == "__main__":
    from unimate_jax.inference import Animator

    np.savez_compressed(HERE / "pin.npz", **flatten(cases(Animator.load())))
    print(f"wrote {HERE / 'pin.npz'}")
