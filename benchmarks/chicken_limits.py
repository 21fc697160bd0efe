#!/usr/bin/env python
"""What the bundled default model does to the Truebones chicken (issue 33, item 7): the README's
limits section quotes this script's figures and shows its strip, docs/chicken_limits.png.

  python benchmarks/chicken_limits.py            # from the repository root; ~2 min on 2 cores

Runs the real commands in-process (`unimate_jax.cli.main`, the bundled model, default steps and
CFG, seed 0):

  unimate animate --asset CHICKEN --prompt "a chicken walks forward" --frames 180 --out walk.bvh
  unimate transfer --prompt "jumps forward" --assets CHICKEN --out transfer/

(CHICKEN: ../shared/data/truebones_chicken/Chicken_Walk.bvh, the same file as the bundled
unimate_jax/assets/truebones_chicken/), and measures every output frame against the real walk:
the lowest joint's height above the walk's floor (`post.motion_floor` of Chicken_Walk.bvh) and
the body's height (top joint minus lowest joint) against the real walk's median. Prints the
figures (and `--json`), and writes a strip of preview frames (the real walk, then the generated
walk at frames 0, 60, where it floats highest and 179, then the jump at frames 0 and 30) (`preview.render_frames`, the
frames `unimate preview` draws) with the figures in the panel titles.
"""
from __future__ import annotations

import argparse
import contextlib
import io as _io
import json
import pathlib
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
CHICKEN = ROOT.parent / "shared" / "data" / "truebones_chicken" / "Chicken_Walk.bvh"
if not CHICKEN.exists():
    CHICKEN = ROOT / "unimate_jax" / "assets" / "truebones_chicken" / "Chicken_Walk.bvh"
STRIP = ROOT / "docs" / "chicken_limits.png"
PANEL_PX = 220


def heights(path, floor):
    """(lowest joint above `floor`, body height) per frame of a BVH output."""
    from unimate_jax import io, kinematics

    pos = kinematics.world_positions(io.load_bvh(path).replace(local_translations=None))
    y = pos[..., 1]
    return y.min(axis=1) - floor, y.max(axis=1) - y.min(axis=1)


def run(*args) -> str:
    from unimate_jax.cli import main

    out = _io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main([str(a) for a in args] + ["--quiet"])
    if rc:
        raise SystemExit(f"unimate {args[0]} failed ({rc})")
    return out.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=pathlib.Path, default=STRIP, help=f"the strip (default {STRIP})")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()

    from PIL import Image

    from unimate_jax import io, kinematics
    from unimate_jax.post import motion_floor
    from unimate_jax.preview import render_frames

    real = kinematics.world_positions(io.load_bvh(CHICKEN).replace(local_translations=None))
    floor = float(motion_floor(real))
    real_height = float(np.median(real[..., 1].max(1) - real[..., 1].min(1)))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        walk_log = run("animate", "--asset", CHICKEN, "--prompt", "a chicken walks forward",
                       "--frames", 180, "--out", tmp / "walk.bvh")
        run("transfer", "--prompt", "jumps forward", "--assets", CHICKEN, "--out", tmp / "transfer",
            "--no-preview")
        walk, jump = tmp / "walk.bvh", tmp / "transfer" / "Chicken_Walk.bvh"
        low_w, tall_w = heights(walk, floor)
        low_j, tall_j = heights(jump, floor)
        f = int(np.argmax(low_w))
        figures = {
            "floor": floor, "real_walk_height": real_height,
            "walk_180": {"max_float": float(low_w[f]), "frame": f,
                         "body_height_there": float(tall_w[f]),
                         "median_float": float(np.median(low_w)),
                         "frames_above_5_units": int((low_w > 5).sum()),
                         "median_body_height": float(np.median(tall_w)),
                         "seams": [l for l in walk_log.splitlines() if l.startswith("seams")]},
            "transfer_jumps_forward": {"float_frame_0": float(low_j[0]),
                                       "max_float": float(low_j.max()),
                                       "frame": int(np.argmax(low_j)),
                                       "median_float": float(np.median(low_j)),
                                       "body_height_frame_0": float(tall_j[0])},
        }
        print(json.dumps(figures, indent=1))
        (img,) = render_frames(io.load_bvh(CHICKEN).replace(local_translations=None), None, [30],
                               title=f"the real walk (Chicken_Walk.bvh), {real_height:.0f} tall")
        panels = [Image.fromarray(img).resize((PANEL_PX, PANEL_PX), Image.LANCZOS)]
        walk_clip = io.load_bvh(walk).replace(local_translations=None)
        jump_clip = io.load_bvh(jump).replace(local_translations=None)
        for clip, frame, what, low, tall in (
                [(walk_clip, k, "walk", low_w, tall_w) for k in (0, 60, f, 179)]
                + [(jump_clip, k, "jumps fwd", low_j, tall_j) for k in (0, 30)]):
            title = (f"{what} frame {frame}: {low[frame]:.1f} up, "
                     f"{tall[frame]:.0f} tall (real {real_height:.0f})")
            (img,) = render_frames(clip, None, [frame], title=title)
            panels.append(Image.fromarray(img).resize((PANEL_PX, PANEL_PX), Image.LANCZOS))
        strip = Image.new("RGB", (PANEL_PX * len(panels), PANEL_PX), "white")
        for k, p in enumerate(panels):
            strip.paste(p, (k * PANEL_PX, 0))
        strip.quantize(colors=64, method=Image.Quantize.MEDIANCUT).save(args.out, optimize=True)
        print(f"wrote {args.out} ({args.out.stat().st_size // 1024} KB)")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
