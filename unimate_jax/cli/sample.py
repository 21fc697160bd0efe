"""`unimate sample`: one clip per line of a JSONL file of pairs (`inference.batch`).

The pairs and every asset path are checked before JAX loads; the model is loaded only when
some clip of the output folder is missing.
"""
from __future__ import annotations

import argparse
import pathlib

from unimate_jax.cli import common
from unimate_jax.inference.batch import read_pairs, sample_pairs


def main(argv=None) -> int:
    """`unimate sample --pairs FILE.jsonl --out DIR [options]`."""
    p = argparse.ArgumentParser(prog="unimate sample", description=(
        "Batch sampling for evaluation: one clip per line of a JSONL file "
        '({"asset": ..., "prompt": ..., "seed": 0, "frames": 60}). Clips of one joint bucket and '
        "frame count share one compiled sampler; existing outputs are skipped, so an "
        "interrupted run resumes."))
    p.add_argument("--pairs", required=True, help="JSONL file of pairs")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--batch-size", type=common.positive(int), default=16,
                   help="clips per sampler call (default 16)")
    common.common_args(p)
    args = p.parse_args(argv)

    pairs = read_pairs(pathlib.Path(args.pairs))
    out = common.check_folder(pathlib.Path(args.out))
    sample_pairs(lambda: common.load_animator(args)[0], pairs, out, batch_size=args.batch_size,
                 steps=args.steps, cfg=args.cfg)
    return 0
