"""Diversity: the average pairwise joint distance among the samples generated for one prompt.

For N samples x_1 .. x_N of shape (T, J, 3) (the paper uses N = 5), diversity is the mean over
the N (N - 1) / 2 pairs of the mean Euclidean distance between corresponding joints,
(1 / T J) sum_t sum_j |x_a[t, j] - x_b[t, j]|, in the length unit of the positions (evaluation
uses the canonical, diameter-scaled frame, so rigs of different size compare). Identical samples
give 0; higher is more diverse.
"""
from __future__ import annotations

import numpy as np

from unimate_jax.errors import UnimateError


class DiversityError(UnimateError, ValueError):
    """Bad diversity input: shapes, fewer than two samples, NaN."""


def diversity(samples) -> float:
    """Mean pairwise joint distance of (N, T, J, 3) samples of one prompt, N >= 2."""
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 4 or x.shape[-1] != 3:
        raise DiversityError(f"samples must be (N, T, J, 3), got shape {x.shape}")
    n = x.shape[0]
    if n < 2:
        raise DiversityError(f"diversity needs at least 2 samples, got {n}")
    if x.shape[1] == 0 or x.shape[2] == 0:
        raise DiversityError(f"samples have no frames or joints: shape {x.shape}")
    if not np.isfinite(x).all():
        raise DiversityError("samples contain NaN or inf values")
    a, b = np.triu_indices(n, k=1)
    # One pair at a time keeps memory at O(T J) for long clips and many samples.
    return float(np.mean([np.linalg.norm(x[i] - x[j], axis=-1).mean() for i, j in zip(a, b)]))
