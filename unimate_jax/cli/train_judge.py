"""`unimate train-judge --out FILE`: trains the bundled text-consistency judge.

The judge itself (features, classifier, scoring) is `unimate_jax.metrics.text_consistency`.
"""
from __future__ import annotations

import argparse
import json

from unimate_jax.metrics.text_consistency import DEFAULT_MODEL, TRAIN_SEED, train_zoo_classifier


def main(argv=None) -> int:
    """`unimate train-judge [--out FILE]`: train the zoo action classifier, report, save it."""
    p = argparse.ArgumentParser(prog="unimate train-judge",
                                description="train the zoo action classifier that scores text consistency")
    p.add_argument("--out", default=str(DEFAULT_MODEL), help="output .npz (default: the bundled file)")
    p.add_argument("--clips-per-motion", type=int, default=24)
    p.add_argument("--hidden", type=int, default=0, help="tanh hidden units (0: logistic regression)")
    p.add_argument("--seed", type=int, default=TRAIN_SEED,
                   help=f"random seed of the training clips and the initialisation (default "
                        f"{TRAIN_SEED}, the bundled judge's)")
    args = p.parse_args(argv)
    model, report = train_zoo_classifier(seed=args.seed, clips_per_motion=args.clips_per_motion,
                                         hidden=args.hidden)
    model.save(args.out)
    print(json.dumps(report, indent=1))
    print(f"wrote {args.out}")
    return 0
