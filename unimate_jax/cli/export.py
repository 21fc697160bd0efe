"""`unimate export`: a training workdir's EMA params, statistics and config as one model file."""
from __future__ import annotations

import argparse
import pathlib
import time

from unimate_jax.cli.common import CommandError
from unimate_jax.inference import model_file
from unimate_jax.train.export import from_workdir


def main(argv=None) -> int:
    """`unimate export --workdir W --out FILE.npz [--step N]`."""
    p = argparse.ArgumentParser(prog="unimate export", description=(
        "Write the EMA params, feature statistics and config of a training workdir as one "
        "model file that loads without Orbax (what the package bundles)."))
    p.add_argument("--workdir", required=True)
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--step", type=int, help="checkpoint step (default: the latest)")
    args = p.parse_args(argv)
    if not args.out.endswith(".npz"):
        raise CommandError(f"--out {args.out!r}: model files end in .npz")

    t0 = time.perf_counter()
    from unimate_jax.train import official  # lazy: the trainer imports JAX and Orbax
    if official.is_official_workdir(args.workdir):   # a fine-tuned released model: converted format
        out = official.export(args.workdir, args.out, args.step)
        print(f"wrote {out}: converted model file ({out.stat().st_size / 1e6:.1f} MB, "
              f"{time.perf_counter() - t0:.1f} s)")
        return 0
    mf = from_workdir(args.workdir, args.step)
    model_file.save(args.out, mf.params, mf.stats, mf.config, mf.fingerprint, step=mf.step,
                    source=f"{pathlib.Path(args.workdir).name} step {mf.step}")
    size = pathlib.Path(args.out).stat().st_size
    print(f"wrote {args.out}: step {mf.step}, {mf.param_count:,} params, {size / 1e6:.1f} MB "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0
