#!/usr/bin/env python
"""Runs one training job as K local CPU processes (jax.distributed + gloo collectives).

  python launch/local_multiprocess.py --num-processes 2 [--devices-per-process 1] \\
      -- --config configs/tiny.py --workdir /tmp/mp --steps 4

Process i runs `launch/train.py <args> --coordinator-address 127.0.0.1:PORT --num-processes K
--process-id i` with `XLA_FLAGS=--xla_force_host_platform_device_count=<devices-per-process>`
(other XLA_FLAGS are kept) and JAX_PLATFORMS=cpu. Process 0 prints to this terminal; the others log to
`<workdir>/process_<i>.log`. If any process fails, the others are stopped and the first
non-zero exit code is returned. This is a test harness for the multi-host code path (the same
code runs under SLURM with one process per node).
"""
from __future__ import annotations

import argparse
import os
import pathlib
import socket
import subprocess
import sys
import time

TRAIN = pathlib.Path(__file__).resolve().parent / "train.py"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _workdir(train_args: list[str]) -> pathlib.Path | None:
    for i, a in enumerate(train_args):
        if a == "--workdir" and i + 1 < len(train_args):
            return pathlib.Path(train_args[i + 1])
        if a.startswith("--workdir="):
            return pathlib.Path(a.split("=", 1)[1])
    return None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-processes", type=int, default=2)
    p.add_argument("--devices-per-process", type=int, default=1)
    p.add_argument("--port", type=int, default=0, help="coordinator port (0 = pick a free one)")
    p.add_argument("train_args", nargs=argparse.REMAINDER, help="-- then the flags of launch/train.py")
    args = p.parse_args(argv)
    train_args = args.train_args[1:] if args.train_args[:1] == ["--"] else args.train_args
    workdir = _workdir(train_args)
    if workdir is None:
        print("error: pass the training flags after --, including --workdir", file=sys.stderr)
        return 2
    workdir.mkdir(parents=True, exist_ok=True)
    address = f"127.0.0.1:{args.port or free_port()}"
    # Keep the caller's other XLA flags; the device count is ours.
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split()
             if not f.startswith("--xla_force_host_platform_device_count")]
    flags.append(f"--xla_force_host_platform_device_count={args.devices_per_process}")
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=" ".join(flags))
    procs, logs = [], []
    for i in range(args.num_processes):
        cmd = [sys.executable, str(TRAIN), *train_args, "--coordinator-address", address,
               "--num-processes", str(args.num_processes), "--process-id", str(i)]
        out = None
        if i:
            out = open(workdir / f"process_{i}.log", "w")
            logs.append(out)
        procs.append(subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT if out else None))
    code = 0
    try:
        while any(pr.poll() is None for pr in procs):
            failed = [pr.returncode for pr in procs if pr.returncode not in (None, 0)]
            if failed:
                code = failed[0]
                break
            time.sleep(0.2)
        code = code or next((pr.returncode for pr in procs if pr.returncode), 0)
    finally:
        for pr in procs:  # only our own children, by handle
            if pr.poll() is None:
                pr.terminate()
        for pr in procs:
            try:
                pr.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pr.kill()
        for f in logs:
            f.close()
    return code


if __name__ == "__main__":
    sys.exit(main())
