#!/usr/bin/env python
"""Thin entry point: flags only, then `unimate_jax.train.loop.train_and_evaluate`.

  python launch/train.py --config configs/tiny.py --workdir /tmp/run --steps 20
  python launch/train.py --config configs/paper.py:bf16 --workdir W --data DIR \\
      [--coordinator-address host:port --num-processes N --process-id i]

Same flags as `unimate train` (see `--help`); errors print as one line with exit code 2.
"""
import sys

from unimate_jax.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
