"""TADiT timings: forward, forward+backward (the flow loss) and N-step CFG sampling.

Prints, per config: compile time (separately), median wall time of a few runs after warm-up,
XLA-counted FLOPs and the achieved FLOP/s, next to this machine's dense f32 matmul FLOP/s
measured in the same run.

  python benchmarks/bench_model.py                       # tiny + paper (B=1, T=60, J=61 -> 64)
  python benchmarks/bench_model.py --config configs/paper.py:bf16 --batch 4 --steps 50
"""
from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from common import matmul_flops_per_s, median_time  # benchmarks/ is on sys.path when run
from unimate_jax.model.info import cost_flops


def _compile(fn, *args, **kw):
    t0 = time.perf_counter()
    compiled = jax.jit(fn, **kw).lower(*args).compile()
    return compiled, time.perf_counter() - t0


def bench(spec: str, batch: int, frames: int | None, joints: int | None, steps: int,
          repeats: int, sample_repeats: int) -> dict:
    from unimate_jax import flow
    from unimate_jax.config_loading import load_config
    from unimate_jax.data.batch import Batch, MotionBatch, joint_bucket
    from unimate_jax.model.tadit import TADiT, example_inputs, init_params
    from unimate_jax.sampling import make_sampler

    config = load_config(spec)
    mc = config.model
    frames = int(frames or mc.num_frames)
    real_joints = int(joints or min(mc.joint_buckets))
    jb = joint_bucket(real_joints, mc.joint_buckets)
    model = TADiT(mc)
    params = init_params(model, jax.random.key(0), joints=jb)
    n_params = sum(int(np.prod(x.shape)) for x in jax.tree.leaves(params))
    x, tau, skel, text, tmask, fmask, drop = example_inputs(mc, batch, frames, jb)
    # the comparison point of docs/performance.md ("Against the official PyTorch implementation"):
    # J real joints padded to the bucket
    skel = skel.replace(joint_mask=skel.joint_mask & (np.arange(jb) < real_joints)[None])
    inputs = (x, tau, skel, text, tmask, fmask, drop)
    res = dict(config=spec, params=n_params, batch=batch, frames=frames, joints=real_joints, bucket=jb)

    fwd, res["forward_compile_s"] = _compile(model.apply, {"params": params}, *inputs)
    res["forward_flops"] = cost_flops(fwd)
    res["forward_s"] = median_time(lambda: fwd({"params": params}, *inputs), repeats)

    motion = MotionBatch(x1=x, frame_mask=fmask, text_tokens=text, text_mask=tmask)
    b = Batch(skeleton=skel, motion=motion)
    grad_fn = lambda p, bb, r: jax.value_and_grad(
        lambda q: flow.loss_fn(q, model.apply, bb, r, config), has_aux=True)(p)
    fb, res["fwd_bwd_compile_s"] = _compile(grad_fn, params, b, jax.random.key(1))
    res["fwd_bwd_flops"] = cost_flops(fb)
    res["fwd_bwd_s"] = median_time(lambda: fb(params, b, jax.random.key(1)), repeats)

    sample = make_sampler(model, config)
    scale = jnp.asarray(config.sampling.cfg_scale, jnp.float32)
    args = (params, jax.random.key(2), skel, text, tmask, fmask, None, None, scale)
    t0 = time.perf_counter()
    compiled = sample.jitted.lower(*args, num_steps=steps).compile()  # the function sample() runs
    res["sample_compile_s"] = time.perf_counter() - t0
    res["sample_s"] = median_time(lambda: compiled(*args), sample_repeats)
    # XLA counts a scan body once: sampling FLOPs = steps x one forward at batch 2B.
    x2 = [np.concatenate([a, a]) for a in (x, tau, text, tmask, fmask, drop)]
    skel2 = jax.tree.map(lambda a: np.concatenate([a, a]), skel)
    fwd2, _ = _compile(model.apply, {"params": params}, x2[0], x2[1], skel2, x2[2], x2[3], x2[4], x2[5])
    res["sample_flops"] = steps * cost_flops(fwd2)
    res["steps"] = steps
    return res


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", nargs="+", default=["configs/tiny.py", "configs/paper.py"])
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--frames", type=int, default=None, help="default: config.model.num_frames (paper: 60)")
    p.add_argument("--joints", type=int, default=None,
                   help="real joints, padded to a bucket (default: 61 for paper, the smallest bucket otherwise)")
    p.add_argument("--steps", type=int, default=50, help="Euler steps of the CFG sampler")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sample-repeats", type=int, default=1)
    args = p.parse_args(argv)

    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}")
    mm = matmul_flops_per_s()
    best = max(mm.values())
    print("dense f32 matmul: " + ", ".join(f"n={n}: {v / 1e9:.1f} GFLOP/s" for n, v in mm.items()), flush=True)
    for spec in args.config:
        joints = args.joints or (61 if "paper" in spec else None)
        r = bench(spec, args.batch, args.frames, joints, args.steps, args.repeats, args.sample_repeats)
        print(f"\n== {spec}: {r['params'] / 1e6:.2f} M params, B={r['batch']} T={r['frames']} "
              f"J={r['joints']} (bucket {r['bucket']})")
        for name, key in (("forward", "forward"), ("forward+backward", "fwd_bwd")):
            s, f = r[f"{key}_s"], r[f"{key}_flops"]
            print(f"  {name:<18} {s * 1e3:10.1f} ms  (compile {r[f'{key}_compile_s']:.1f} s)  "
                  f"{f / 1e9:8.2f} GFLOP  {f / s / 1e9:7.1f} GFLOP/s = {f / s / best:5.1%} of matmul")
        s, f = r["sample_s"], r["sample_flops"]
        print(f"  {'sample ' + str(r['steps']) + '-step CFG':<18} {s * 1e3:10.1f} ms  (compile "
              f"{r['sample_compile_s']:.1f} s)  {f / 1e9:8.2f} GFLOP  {f / s / 1e9:7.1f} GFLOP/s = "
              f"{f / s / best:5.1%} of matmul; {r['batch'] / s:.3f} clips/s", flush=True)


if __name__ == "__main__":
    main()
