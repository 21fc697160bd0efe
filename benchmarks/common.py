"""Shared by the benchmark scripts: wall-clock medians and this machine's dense-matmul rate."""
from __future__ import annotations

import statistics
import time


def median_time(fn, repeats: int) -> float:
    """Median wall time of `fn()` (its result blocked on) over `repeats` calls."""
    import jax

    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def matmul_flops_per_s(sizes=(512, 1024, 2048), repeats: int = 5) -> dict:
    """Dense f32 matmul throughput (FLOP/s) of a jitted square matmul, per size."""
    import jax
    import jax.numpy as jnp

    out = {}
    for n in sizes:
        a = jax.random.normal(jax.random.key(0), (n, n), jnp.float32)
        f = jax.jit(lambda x: x @ x)
        jax.block_until_ready(f(a))
        out[n] = 2.0 * n ** 3 / median_time(lambda: f(a), repeats)
    return out
