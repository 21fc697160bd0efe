"""`unimate zoo`: write the procedural skeleton zoo (`data.zoo.make_zoo`) to a folder."""
from __future__ import annotations

import argparse

from unimate_jax.data.zoo import FAMILIES, NAME_STYLES, make_zoo


def main(argv: list[str] | None = None) -> int:
    """`unimate zoo --out DIR [--families ...] [--clips-per-family N] [--skeletons-per-family N]
    [--frames T] [--seed S] [--name-styles ...]`; an --out that is a file, or lies under one, is
    an OSError the CLI prints as one line."""
    parser = argparse.ArgumentParser(prog="unimate zoo", description=(
        "Writes the procedural zoo as BVH clips + a captions.json (`make_zoo`, `unimate zoo`)."))
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--families", nargs="+", choices=FAMILIES, default=None,
                        help="families to generate (default: all)")
    parser.add_argument("--clips-per-family", type=int, default=8)
    parser.add_argument("--skeletons-per-family", type=int, default=2)
    parser.add_argument("--frames", type=int, default=90, help="frames per clip at 30 fps")
    parser.add_argument("--seed", type=int, default=0,
                        help="random seed of the rigs and clips (default 0): the same seed gives "
                             "the same zoo")
    parser.add_argument("--name-styles", nargs="+", choices=NAME_STYLES, default=None,
                        help="joint-naming styles drawn per skeleton (default: the builder's names)")
    args = parser.parse_args(argv)
    summary = make_zoo(args.out, args.families, args.clips_per_family, args.frames, args.seed,
                       args.skeletons_per_family, progress=True, name_styles=args.name_styles)
    print(f"wrote {summary.num_clips} clips ({summary.num_frames} frames) of "
          f"{len(summary.families)} families to {summary.out_dir}")
    return 0
