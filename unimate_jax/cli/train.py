"""`unimate train`: the flags of a training run -> `train.loop.train_and_evaluate`.

The persistent compilation cache (`train.compilation_cache`, on by default) is switched on here,
not in the library: it is a process-wide setting.
"""
from __future__ import annotations

import argparse

from unimate_jax.cli.common import enable_compilation_cache
from unimate_jax.config_loading import apply_overrides, load_config
from unimate_jax.model.config import validate_model_config
from unimate_jax.train.loop import train_and_evaluate


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="unimate train", description=(
        "Train TADiT from a python config; resumes automatically from WORKDIR/checkpoints."))
    p.add_argument("--config", required=True, help="configs/X.py[:variant,tokens]")
    p.add_argument("--workdir", required=True, help="checkpoints + metrics.jsonl go here")
    p.add_argument("--steps", type=int, help="override train.steps")
    p.add_argument("--data", help="preprocessed shard directory (overrides data.dir)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config key, e.g. --set train.batch_size=16 (repeatable)")
    # Multi-process plumbing (launch/local_multiprocess.py sets these; SLURM needs none).
    p.add_argument("--coordinator-address", dest="coordinator_address",
                   help="host:port of process 0")
    p.add_argument("--num-processes", dest="num_processes", type=int,
                   help="number of processes of the job")
    p.add_argument("--process-id", dest="process_id", type=int,
                   help="this process's index, 0 .. num-processes - 1")
    return p


def config_from_args(args):
    """The config of `unimate train` flags: file + variants, --set overrides, then flags.

    The model section is validated after every override, so an impossible `--set` is a
    ConfigError (one line) before anything is built.
    """
    config = load_config(args.config)
    apply_overrides(config, args.set)
    if args.steps is not None:
        apply_overrides(config, [f"train.steps={args.steps}"])
    if args.data is not None:
        config.data.dir = args.data
    if args.coordinator_address or args.num_processes or args.process_id is not None:
        config.mesh.distributed = True
        config.mesh.coordinator_address = args.coordinator_address or ""
        config.mesh.num_processes = int(args.num_processes or 0)
        config.mesh.process_id = -1 if args.process_id is None else int(args.process_id)
    validate_model_config(config.model)
    return config


def main(argv=None) -> int:
    """`unimate train ...`; errors from bad input propagate as UnimateError (the CLI prints one line)."""
    args = build_parser().parse_args(argv)
    config = config_from_args(args)
    if config.train.get("compilation_cache", True):
        enable_compilation_cache(config)
    train_and_evaluate(config, args.workdir)
    return 0
