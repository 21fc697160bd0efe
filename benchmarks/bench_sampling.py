#!/usr/bin/env python
"""Sampling speed against this machine's limit, in one run (issue: sampling speed).

Prints, for one config and one rig size (real joints padded to the config's joint bucket):
  - the dense f32 matmul rate (the reference every FLOP/s figure is a fraction of);
  - the forward at each batch (default 1, 2 and 16): wall time, XLA-counted FLOPs, FLOP/s;
  - a CFG clip's time at batch 1 and 16 (the CFG forward runs at 2B): the jitted Euler scan is
    timed at `--scan-steps` steps and extrapolated linearly to `--steps` (said in the output);
  - per-clip throughput at batch 16 relative to batch 1;
  - the compile count of the sampler over rigs of 8 to 128 joints (one-step scans; the count
    depends only on the config's joint buckets).

  python benchmarks/bench_sampling.py                                   # default model, 41 joints
  python benchmarks/bench_sampling.py --config configs/paper.py --batches 1,2 --clip-batches 1
"""
from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from common import matmul_flops_per_s, median_time  # benchmarks/ is on sys.path when run
from unimate_jax.model.info import cost_flops


def _setup(spec: str, joints: int):
    from unimate_jax.config_loading import load_config
    from unimate_jax.model.batch import joint_bucket
    from unimate_jax.model.tadit import TADiT, init_params

    config = load_config(spec)
    bucket = joint_bucket(joints, tuple(config.model.joint_buckets))
    model = TADiT(config.model)
    params = init_params(model, jax.random.key(0), joints=bucket)
    return config, model, params, bucket


def _inputs(config, batch: int, frames: int, joints: int, bucket: int):
    from unimate_jax.model.tadit import example_inputs

    x, tau, skel, text, tmask, fmask, drop = example_inputs(config.model, batch, frames, bucket, text_len=16)
    # `joints` real joints padded to the bucket, as a real rig would be
    skel = skel.replace(joint_mask=skel.joint_mask & (np.arange(bucket) < joints)[None])
    return x, tau, skel, text, tmask, fmask, drop


def forward(model, params, config, batch, frames, joints, bucket, repeats) -> dict:
    args = _inputs(config, batch, frames, joints, bucket)
    t0 = time.perf_counter()
    fn = jax.jit(model.apply).lower({"params": params}, *args).compile()
    compile_s = time.perf_counter() - t0
    s = median_time(lambda: fn({"params": params}, *args), repeats)
    return dict(batch=batch, seconds=s, flops=cost_flops(fn), compile_s=compile_s)


def clip(model, params, config, batch, frames, joints, bucket, scan_steps, steps, fwd2) -> dict:
    """Per-clip time of a `steps`-step CFG clip at `batch`, from a `scan_steps`-step scan."""
    from unimate_jax.sampling import make_sampler

    _, _, skel, text, tmask, fmask, _ = _inputs(config, batch, frames, joints, bucket)
    sample = make_sampler(model, config)
    call = (params, jax.random.key(0), skel, text, tmask, fmask, None, None, jnp.asarray(3.0, jnp.float32), None)
    fn = sample.jitted.lower(*call, num_steps=scan_steps).compile()
    s = median_time(lambda: fn(*call), 2)
    total = s * steps / scan_steps
    return dict(batch=batch, scan_steps=scan_steps, scan_s=s, clip_s=total / batch,
                flops_per_s=fwd2 * scan_steps / s)


def compile_count(spec: str, frames: int) -> dict:
    """Sampler compiles over rigs of 8..128 joints (one per joint bucket) and their total time."""
    from unimate_jax.config_loading import load_config
    from unimate_jax.model.batch import joint_bucket
    from unimate_jax.model.tadit import TADiT, init_params
    from unimate_jax.sampling import make_sampler

    config = load_config(spec)
    model = TADiT(config.model)
    params = init_params(model, jax.random.key(0))
    sample = make_sampler(model, config)
    sizes = list(range(8, 129, 4))
    t0 = time.perf_counter()
    for j in sizes:
        bucket = joint_bucket(j, tuple(config.model.joint_buckets))
        _, _, skel, text, tmask, fmask, _ = _inputs(config, 1, frames, j, bucket)
        jax.block_until_ready(sample(params, jax.random.key(0), skel, text, tmask, fmask, num_steps=1))
    waste = [joint_bucket(j, tuple(config.model.joint_buckets)) / j - 1 for j in range(8, 129)]
    return dict(config=spec, rig_sizes=f"{sizes[0]}..{sizes[-1]} step 4", rigs=len(sizes),
                compiles=int(sample.jitted._cache_size()), seconds=time.perf_counter() - t0,
                buckets=list(config.model.joint_buckets), mean_padding=float(np.mean(waste)),
                max_padding=float(np.max(waste)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/default.py")
    p.add_argument("--joints", type=int, default=41, help="real joints (41: the Truebones chicken)")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--batches", default="1,2,16", help="forward batch sizes")
    p.add_argument("--clip-batches", default="1,16", help="CFG clip batch sizes")
    p.add_argument("--steps", type=int, default=50, help="Euler steps of the clip")
    p.add_argument("--scan-steps", type=int, default=10, help="steps actually run (then extrapolated)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--compile-config", default=None, help="default: --config; '' skips the count")
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args(argv)

    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}")
    mm = matmul_flops_per_s()
    best = max(mm.values())
    print("dense f32 matmul: " + ", ".join(f"n={n}: {v / 1e9:.1f} GFLOP/s" for n, v in mm.items()), flush=True)
    config, model, params, bucket = _setup(args.config, args.joints)
    n_params = sum(int(np.prod(x.shape)) for x in jax.tree.leaves(params))
    print(f"\n{args.config}: {n_params / 1e6:.2f} M params, T={args.frames} (+1 skeleton slot), "
          f"J={args.joints} real joints in the {bucket}-joint bucket")
    res = dict(matmul_flops_per_s=best, config=args.config, joints=args.joints, bucket=bucket,
               frames=args.frames, forward=[], clip=[])
    fwd_by_batch = {}
    for b in sorted({int(x) for x in args.batches.split(",")} | {2 * int(c) for c in args.clip_batches.split(",")}):
        r = forward(model, params, config, b, args.frames, args.joints, bucket, args.repeats)
        fwd_by_batch[b] = r
        shown = str(b) in args.batches.split(",")
        if shown:
            res["forward"].append(r)
        tag = "" if shown else "  (the CFG forward of a clip batch)"
        print(f"  forward B={b:<3} {r['seconds'] * 1e3:9.1f} ms  {r['flops'] / 1e9:8.2f} GFLOP  "
              f"{r['flops'] / r['seconds'] / 1e9:6.1f} GFLOP/s = {r['flops'] / r['seconds'] / best:5.1%} "
              f"of matmul  (compile {r['compile_s']:.1f} s){tag}", flush=True)
    for b in (int(x) for x in args.clip_batches.split(",")):
        r = clip(model, params, config, b, args.frames, args.joints, bucket, args.scan_steps,
                 args.steps, fwd_by_batch[2 * b]["flops"])
        res["clip"].append(r)
        print(f"  {args.steps}-step CFG clip, batch {b:<3} {r['clip_s']:8.2f} s per clip "
              f"({1 / r['clip_s']:.3f} clips/s; {args.scan_steps} steps run in {r['scan_s']:.2f} s, "
              f"extrapolated)  {r['flops_per_s'] / 1e9:6.1f} GFLOP/s = {r['flops_per_s'] / best:5.1%} "
              "of matmul", flush=True)
    if len(res["clip"]) > 1:
        gain = res["clip"][0]["clip_s"] / res["clip"][-1]["clip_s"]
        res["batch_gain"] = gain
        print(f"  per-clip throughput, batch {res['clip'][-1]['batch']} vs {res['clip'][0]['batch']}: {gain:.2f}x")
    spec = args.config if args.compile_config is None else args.compile_config
    if spec:
        c = compile_count(spec, args.frames)
        res["compile_count"] = c
        print(f"\ncompile count ({c['config']}, buckets {c['buckets']}): {c['compiles']} compiles for "
              f"{c['rigs']} rigs of {c['rig_sizes']} joints ({c['seconds']:.1f} s); padding over 8..128 "
              f"joints: mean {c['mean_padding']:.1%}, max {c['max_padding']:.1%}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
