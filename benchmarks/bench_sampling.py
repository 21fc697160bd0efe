#!/usr/bin/env python
"""Sampling speed against this machine's limit, in one run (issue: sampling speed).

Prints, for one config and one rig size (real joints padded to the config's joint bucket):
  - the dense matmul rate of the model's compute dtype (for `:bf16`, bf16 operands with f32
    output, and the f32 rate as well), at the start and again around every timing: each FLOP/s
    figure is a fraction of the rate measured just before and after it (`bracketed`);
  - the forward at each batch (default 1, 2 and 16): wall time, XLA-counted FLOPs, FLOP/s;
  - a CFG clip's time at batch 1 and 16 (the CFG forward runs at 2B): the jitted Euler scan is
    timed at `--scan-steps` steps and extrapolated linearly to `--steps` (said in the output);
  - per-clip throughput at batch 16 relative to batch 1;
  - the cost of CFG: one forward at 2B (what the sampler runs) vs two forwards at B (the way the
    PyTorch originals call the model), from the same forward timings;
  - where one block's time goes at the clip's CFG shape (`--breakdown`): the dense projections
    and the SwiGLU, the joint and temporal attention cores, and the rest (norms, RoPE, layout);
  - the compile count of the sampler over rigs of 8 to 128 joints (one-step scans; the count
    depends only on the config's joint buckets).

  python benchmarks/bench_sampling.py                                   # default model, 41 joints
  python benchmarks/bench_sampling.py --config configs/paper.py --batches 1,2 --clip-batches 1
  python benchmarks/bench_sampling.py --config configs/paper.py:bf16 --batches 1,2 --clip-batches 1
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
    from unimate_jax.data.batch import joint_bucket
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
    s, ref = bracketed(lambda: median_time(lambda: fn({"params": params}, *args), repeats), config.model.dtype)
    return dict(batch=batch, seconds=s, flops=cost_flops(fn), compile_s=compile_s, matmul_flops_per_s=ref)


def compile_clip(model, params, config, batch, frames, joints, bucket, scan_steps):
    """The `scan_steps`-step CFG sampler at `batch`, compiled: a no-argument callable."""
    from unimate_jax.sampling import make_sampler

    _, _, skel, text, tmask, fmask, _ = _inputs(config, batch, frames, joints, bucket)
    sample = make_sampler(model, config)
    call = (params, jax.random.key(0), skel, text, tmask, fmask, None, None, jnp.asarray(3.0, jnp.float32), None)
    fn = sample.jitted.lower(*call, num_steps=scan_steps).compile()
    jax.block_until_ready(fn(*call))
    return lambda: fn(*call)


def bracketed(fn, dtype: str):
    """(fn(), the matmul rate measured just before and just after it, averaged).

    The machine's speed drifts (up to 15% within ten minutes on the 2-core development VM), so
    each share-of-matmul figure is taken against the rate measured around its own timing, not
    only against the one at the start of the run."""
    rate = lambda: max(matmul_flops_per_s(sizes=(1024, 2048), repeats=3, dtype=dtype).values())
    before = rate()
    out = fn()
    return out, (before + rate()) / 2


def time_clips(runs: dict, repeats: int, dtype: str) -> dict:
    """{batch: (median seconds, median bracketing matmul rate)} of each compiled scan in `runs`
    ({batch: fn}), timed in interleaved rounds (batch 1, batch 16, batch 1, ...) so that a drift
    in the machine's speed hits every batch alike and the batch-gain ratio stays a same-run ratio."""
    times = {b: [] for b in runs}
    for _ in range(repeats):
        for b, fn in runs.items():
            times[b].append(bracketed(lambda: median_time(fn, 1), dtype))
    return {b: tuple(float(np.median(col)) for col in zip(*t)) for b, t in times.items()}


def breakdown(config, batch: int, frames: int, bucket: int, repeats: int) -> dict:
    """Seconds per part of ONE TADiT block at (batch, frames + 1, bucket) tokens, each part jitted
    on its own (so XLA cannot fuse across parts: the sum is an upper bound on the block)."""
    from unimate_jax.model.attention import attention
    from unimate_jax.model.rope import rotate

    mc = config.model
    b, f, j, d, h, ffn = batch, frames + 1, bucket, mc.d_model, mc.num_heads, mc.ffn_dim
    hd = d // h
    r = lambda *shape: jax.random.normal(jax.random.key(len(shape)), shape, jnp.float32)
    z, w, w1, w2 = r(b, f, j, d), r(d, d) * 0.1, r(d, ffn) * 0.1, r(ffn, d) * 0.1
    qj, qt = r(b, f, h, j, hd), r(b, j, h, f, hd)
    bias, ang = r(b, 1, h, j, j), r(b, 1, j, hd // 2)
    jmask, tmask = jnp.ones((b, 1, 1, 1, j), bool), jnp.ones((b, 1, 1, 1, f), bool)
    rms = lambda x: x * jax.lax.rsqrt(jnp.mean(x * x, -1, keepdims=True) + 1e-6)
    parts = {  # name: (fn, arg, calls per block)
        "q/k/v/out projections": (lambda x: x @ w, z, 8),
        "SwiGLU": (lambda x: (jax.nn.silu(x @ w1) * (x @ w1 * 2)) @ w2, z, 1),
        "joint attention core": (lambda q: attention(q, q, q, bias=bias, mask=jmask), qj, 1),
        "temporal attention core": (lambda q: attention(q, q, q, mask=tmask), qt, 1),
        "RMSNorm + AdaLN modulation": (lambda x: rms(x) * 1.1 + 0.2, z, 3),
        "QK-norm + RoPE": (lambda q: rotate(rms(q) * 1.1, ang), qj, 4),
        "temporal layout swaps": (lambda x: jnp.swapaxes(x, 1, 2) * 2.0, z, 2),
    }
    out = {}
    for name, (fn, arg, n) in parts.items():
        c = jax.jit(fn).lower(arg).compile()
        out[name] = n * median_time(lambda: c(arg), repeats)
    return out


def compile_count(spec: str, frames: int) -> dict:
    """Sampler compiles over rigs of 8..128 joints (one per joint bucket) and their total time."""
    from unimate_jax.config_loading import load_config
    from unimate_jax.data.batch import joint_bucket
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
    p.add_argument("--breakdown", action=argparse.BooleanOptionalAction, default=True,
                   help="time the parts of one block at the batch-1 clip's CFG shape")
    p.add_argument("--compile-config", default=None, help="default: --config; '' skips the count")
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args(argv)

    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}")
    config, model, params, bucket = _setup(args.config, args.joints)
    # The reference rate is the matmul of the model's compute dtype (bf16 operands, f32 output
    # for the bf16 variant); the f32 rate is printed too, to compare runs across dtypes.
    dtypes = dict.fromkeys(["float32", str(config.model.dtype)])
    for dtype in dtypes:
        mm = matmul_flops_per_s(dtype=dtype)
        dtypes[dtype] = max(mm.values())
        print(f"dense {dtype} matmul: " + ", ".join(f"n={n}: {v / 1e9:.1f} GFLOP/s" for n, v in mm.items()),
              flush=True)
    best = dtypes[str(config.model.dtype)]
    n_params = sum(int(np.prod(x.shape)) for x in jax.tree.leaves(params))
    print(f"\n{args.config}: {n_params / 1e6:.2f} M params, T={args.frames} (+1 skeleton slot), "
          f"J={args.joints} real joints in the {bucket}-joint bucket")
    res = dict(matmul_flops_per_s=best, matmul_by_dtype=dtypes, config=args.config, joints=args.joints, bucket=bucket,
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
              f"{r['flops'] / r['seconds'] / 1e9:6.1f} GFLOP/s = {r['flops'] / r['seconds'] / r['matmul_flops_per_s']:5.1%} "
              f"of matmul {r['matmul_flops_per_s'] / 1e9:.0f}  (compile {r['compile_s']:.1f} s){tag}", flush=True)
    clip_batches = [int(x) for x in args.clip_batches.split(",")]
    runs = {b: compile_clip(model, params, config, b, args.frames, args.joints, bucket, args.scan_steps)
            for b in clip_batches}
    for b, (s, ref) in time_clips(runs, max(args.repeats, 2), config.model.dtype).items():
        r = dict(batch=b, scan_steps=args.scan_steps, scan_s=s, clip_s=s * args.steps / args.scan_steps / b,
                 flops_per_s=fwd_by_batch[2 * b]["flops"] * args.scan_steps / s, matmul_flops_per_s=ref)
        res["clip"].append(r)
        print(f"  {args.steps}-step CFG clip, batch {b:<3} {r['clip_s']:8.2f} s per clip "
              f"({1 / r['clip_s']:.3f} clips/s; {args.scan_steps} steps run in {r['scan_s']:.2f} s, "
              f"extrapolated)  {r['flops_per_s'] / 1e9:6.1f} GFLOP/s = {r['flops_per_s'] / ref:5.1%} "
              f"of matmul {ref / 1e9:.0f}", flush=True)
    for b in clip_batches:
        one, two = fwd_by_batch.get(b), fwd_by_batch[2 * b]
        if one is not None:
            res.setdefault("cfg_cost", []).append(dict(batch=b, one_2b_s=two["seconds"], two_b_s=2 * one["seconds"]))
            print(f"  CFG at batch {b}: one forward at {2 * b} {two['seconds'] * 1e3:.1f} ms vs two at {b} "
                  f"{2 * one['seconds'] * 1e3:.1f} ms ({2 * one['seconds'] / two['seconds']:.2f}x)")
    if len(res["clip"]) > 1:
        gain = res["clip"][0]["clip_s"] / res["clip"][-1]["clip_s"]
        res["batch_gain"] = gain
        print(f"  per-clip throughput, batch {res['clip'][-1]['batch']} vs {res['clip'][0]['batch']}: {gain:.2f}x")
    if args.breakdown:
        b = 2 * int(args.clip_batches.split(",")[0])
        parts = breakdown(config, b, args.frames, bucket, args.repeats)
        res["breakdown"] = parts
        total = sum(parts.values())
        print(f"\none block at B={b} (CFG of batch {b // 2}), T+1={args.frames + 1}, J={bucket}, parts jitted "
              f"separately (sum {total * 1e3:.1f} ms; x{config.model.num_blocks} blocks):")
        for name, sec in parts.items():
            print(f"  {name:<28} {sec * 1e3:8.2f} ms  {sec / total:6.1%}")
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
