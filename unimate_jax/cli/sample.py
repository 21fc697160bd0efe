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
    if common.is_converted(args.checkpoint):
        load = converted_loader(args, pairs, out)
    else:
        load = lambda: common.load_animator(args)[0]  # noqa: E731
    sample_pairs(load, pairs, out, batch_size=args.batch_size, steps=args.steps, cfg=args.cfg)
    return 0


def converted_loader(args, pairs, out):
    """The loader of a converted released model: every asset still to sample is checked against
    the model (joint count, facing, normalization) when it loads, before any clip is sampled.
    All rigs share the model's slot count, so each batch is one call of one compiled sampler."""
    from unimate_jax.inference.batch import output_path

    common.check_official_args(args)
    for pr in pairs:
        if pr.frames not in (None, 60):
            raise common.CommandError(f"{args.pairs} line {pr.line}: frames {pr.frames}; the "
                                      "released models generate 60 frames")

    def load():
        from unimate_jax import io

        todo = {pr.asset for k, pr in enumerate(pairs)
                if not output_path(out, k, pr.asset).exists()}
        skeletons = []
        for asset in sorted(todo):
            rigged, _ = io.load_source(pathlib.Path(asset))
            fps = rigged.animations[0].fps if rigged.animations else 30.0
            skeletons.append((rigged.skeleton, fps, asset))
        return common.load_official(args, skeletons)[0]
    return load
