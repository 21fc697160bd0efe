#!/usr/bin/env python
"""Where the released v2 model's forward goes on this machine (no official code needed).

Random weights of the `uniml3d_f60_v2` config cut to `--blocks` (default 1 and 3) blocks, batch
2, `--slots` joint slots (default 48: a 41-joint rig's Euler slots), 60 frames. Prints per cut
the forward's time (best of 3), XLA's FLOP count and the dense matmul rate; then the per-block
time and FLOP rate (the difference of the two cuts), what lies outside the blocks, and the
model's own matmuls and attention cores timed alone at its shapes.

  python benchmarks/bench_official_blocks.py [--blocks 1 3] [--slots 48]
"""
from __future__ import annotations

import argparse
import copy
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "configs" / "released"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def best(fn, *args, repeats: int = 3) -> float:
    import jax

    jax.block_until_ready(fn(*args))
    out = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        out = min(out, time.perf_counter() - t0)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--blocks", type=int, nargs=2, default=(1, 3))
    p.add_argument("--slots", type=int, default=48)
    args = p.parse_args()

    import jax
    import jax.numpy as jnp
    import uniml3d_f60_v2 as v2
    from common import matmul_flops_per_s

    from unimate_jax.model.attention import attention
    from unimate_jax.model.tadit import TADiT
    from unimate_jax.official import family
    from unimate_jax.official.forward import model_inputs

    rate = lambda: max(matmul_flops_per_s(sizes=(1024, 2048), repeats=3).values())
    rng = np.random.default_rng(0)
    b, j, t = 2, args.slots, 60
    normal = lambda *s: rng.normal(size=s).astype(np.float32)
    cond = {"n_joints": np.full(b, min(41, j)), "tpos_first_frame": normal(b, j, 12),
            "tpos_first_frame_parents": normal(b, j, 12), "joint_depths": rng.integers(0, 10, (b, j)),
            "joint_relations": rng.integers(0, 6, (b, j, j)), "graph_dist": rng.integers(0, 6, (b, j, j)),
            "spectral_feats": normal(b, j, 8), "joint_names_emb": normal(b, j, 768),
            "caption_emb": normal(b, 768)}
    cond = {k: jnp.asarray(v.astype(np.int32) if v.dtype.kind == "i" else v) for k, v in cond.items()}
    x, ts = jnp.asarray(normal(b, j, 12, t)), jnp.full((b,), 0.3)
    res = {}
    for n in args.blocks:
        off = copy.deepcopy(v2.OFFICIAL)
        off["model"]["num_layers"] = n
        mc = family.model_config(off).model
        inputs = model_inputs(mc, x, ts, cond, False)
        params = jax.jit(TADiT(mc).init)(jax.random.PRNGKey(0), *inputs)["params"]
        fwd = jax.jit(lambda p, x, t, c, mc=mc: TADiT(mc).apply({"params": p}, *model_inputs(mc, x, t, c, False)))
        cost = fwd.lower(params, x, ts, cond).compile().cost_analysis()
        flops = float((cost[0] if isinstance(cost, list) else cost).get("flops", 0.0))
        res[n] = (best(fwd, params, x, ts, cond), flops, rate())
        print(f"{n} block(s): {res[n][0]:.3f} s, {flops / 1e9:.1f} GFLOP (XLA), matmul rate "
              f"{res[n][2] / 1e9:.1f} GFLOP/s", flush=True)
    (n0, n1) = args.blocks
    (t0, f0, r0), (t1, f1, r1) = res[n0], res[n1]
    per, fper = (t1 - t0) / (n1 - n0), (f1 - f0) / (n1 - n0)
    print(f"per block: {per:.3f} s, {fper / 1e9:.1f} GFLOP, {fper / per / 1e9:.1f} GFLOP/s "
          f"({100 * fper / per / ((r0 + r1) / 2):.0f}% of the matmul rate)")
    print(f"outside the blocks: {t0 - n0 * per:.3f} s, {(f0 - n0 * fper) / 1e9:.1f} GFLOP")

    # The block's parts alone at its shapes (tokens = b * 61 rows * slots).
    tokens, d = b * (t + 1) * j, 512
    mm = jax.jit(lambda a, w: a @ w)
    for name, k, n in (("attention projection", d, d), ("SwiGLU input projection", d, 1365),
                       ("SwiGLU output projection", 1365, d)):
        s = best(mm, jnp.asarray(normal(tokens, k)), jnp.asarray(normal(k, n)))
        print(f"{name} {tokens}x{k}x{n}: {s * 1e3:.1f} ms, {2 * tokens * k * n / s / 1e9:.1f} GFLOP/s")
    core = jax.jit(lambda q, bias, m: attention(q, q, q, bias=bias, mask=m))
    q = jnp.asarray(normal(b, t + 1, 8, j, 64))
    s = best(core, q, jnp.asarray(normal(b, 1, 8, j, j)), jnp.ones((b, t + 1, 1, 1, j), bool))
    print(f"joint attention core: {s * 1e3:.1f} ms")
    q = jnp.asarray(normal(b, j, 8, t + 1, 64))
    s = best(core, q, None, jnp.ones((b, 1, 1, 1, t + 1), bool))
    print(f"temporal attention core: {s * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
