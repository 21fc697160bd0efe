"""Shared by the benchmark scripts: wall-clock medians and this machine's dense-matmul rate."""
from __future__ import annotations

import functools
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


def matmul_flops_per_s(sizes=(512, 1024, 2048), repeats: int = 5, dtype: str = "float32") -> dict:
    """Dense matmul throughput (FLOP/s) of a jitted square matmul, per size.

    dtype "bfloat16": bf16 operands with float32 accumulation and output, the dot the model's
    bf16 variant runs (on CPUs with AMX it is several times the f32 rate).
    """
    import jax
    import jax.numpy as jnp

    f = _square_matmul()
    out = {}
    for n in sizes:
        a = jax.random.normal(jax.random.key(0), (n, n), jnp.float32).astype(dtype)
        jax.block_until_ready(f(a))
        out[n] = 2.0 * n ** 3 / median_time(lambda: f(a), repeats)
    return out


@functools.cache
def _square_matmul():
    """One jitted x @ x (f32 output) for every call, so repeated rate checks compile once per shape."""
    import jax
    import jax.numpy as jnp

    return jax.jit(lambda x: jnp.dot(x, x, preferred_element_type=jnp.float32))
