"""Square-root balanced sampling over skeleton types (paper appendix "Balanced Sampling").

Each instance of skeleton type i (n_i clips of that type) gets weight w_i = n_i^-alpha, so a type's
total probability is proportional to n_i^(1 - alpha): alpha = 0.5 is square-root sampling,
alpha = 0 uniform over instances, alpha = 1 uniform over types.

Implementation choice: the index stream is a grain `MapDataset` (`grain.MapDataset.range` over
steps, `.map` to the step's global batch of clip indices, `.map` to this process's slice), because
grain 0.2.19's MapDataset gives exactly what resumable multi-host sampling needs: random access by
step (so "the batch at step k" is a pure function of (seed, k), and resuming is `start_step=k` or
the iterator's `get_state()/set_state()`), lazy infinite length, and order-preserving prefetch
threads in `to_iter_dataset`. The randomness itself is explicit rather than grain's `random_map`:
the global batch of step k is drawn i.i.d. (with replacement) from the weights with
`np.random.default_rng((seed, k))`, so streams do not depend on grain's internal seed derivation.
Every process draws the same global batch and keeps rows [p * B / P, (p + 1) * B / P): the
per-process batches are disjoint slices of one global batch and together are exactly it.
"""
from __future__ import annotations

import collections
from typing import Hashable, Sequence

import numpy as np

from unimate_jax.errors import UnimateError

# Steps addressable by the lazy stream; far beyond any training run and still an int64.
MAX_STEPS = 2**62


class SamplerError(UnimateError, ValueError):
    """Bad sampler arguments (empty dataset, batch not divisible by the process count, ...)."""


def balanced_weights(skeleton_types: Sequence[Hashable], alpha: float = 0.5) -> np.ndarray:
    """Per-instance sampling probabilities p_k proportional to n_{type(k)}^-alpha.

    Args:
      skeleton_types: one skeleton-type label per clip (N,).
      alpha: balancing exponent (0 uniform over clips, 0.5 square root, 1 uniform over types).
    Returns:
      (N,) float64 probabilities summing to one.
    """
    if len(skeleton_types) == 0:
        raise SamplerError("cannot sample from an empty dataset (no skeleton types)")
    if not np.isfinite(alpha):
        raise SamplerError(f"alpha must be finite, got {alpha}")
    counts = collections.Counter(skeleton_types)
    n = np.asarray([counts[t] for t in skeleton_types], np.float64)
    w = n ** -float(alpha)
    return w / w.sum()


class BalancedSampler:
    """Deterministic, random-access stream of global batches of clip indices.

    Args:
      skeleton_types: skeleton-type label per clip.
      global_batch_size: B, clips per step over all processes.
      seed: stream seed.
      alpha: balancing exponent.
      process_index, process_count: this process's slice of each global batch.
    """

    def __init__(self, skeleton_types: Sequence[Hashable], global_batch_size: int, *, seed: int,
                 alpha: float = 0.5, process_index: int = 0, process_count: int = 1):
        if global_batch_size <= 0:
            raise SamplerError(f"global batch size must be positive, got {global_batch_size}")
        if process_count <= 0 or not 0 <= process_index < process_count:
            raise SamplerError(f"process_index {process_index} outside [0, {process_count})")
        if global_batch_size % process_count:
            raise SamplerError(f"global batch size {global_batch_size} is not divisible by "
                               f"the process count {process_count}")
        self.probabilities = balanced_weights(skeleton_types, alpha)
        self._cdf = np.cumsum(self.probabilities)
        self._cdf[-1] = 1.0
        self.global_batch_size = int(global_batch_size)
        self.seed = int(seed)
        self.alpha = float(alpha)
        self.process_index = int(process_index)
        self.process_count = int(process_count)
        self.per_process = self.global_batch_size // self.process_count

    def __len__(self) -> int:
        return MAX_STEPS

    def global_indices(self, step: int) -> np.ndarray:
        """(B,) int64 clip indices of the global batch at `step`."""
        if step < 0:
            raise SamplerError(f"step must be non-negative, got {step}")
        u = np.random.default_rng((self.seed, int(step))).random(self.global_batch_size)
        return np.searchsorted(self._cdf, u, side="right").astype(np.int64)

    def slots(self) -> slice:
        """This process's rows of every global batch."""
        start = self.process_index * self.per_process
        return slice(start, start + self.per_process)

    def __getitem__(self, step: int) -> np.ndarray:
        """(B / P,) int64 clip indices this process loads at `step`."""
        return self.global_indices(step)[self.slots()]

    def dataset(self, start_step: int = 0):
        """`grain.MapDataset` whose element k is `(step, indices)` for step = start_step + k."""
        import grain  # lazy: grain imports JAX; data.loader (so configs) import this without JAX

        return grain.MapDataset.range(int(start_step), MAX_STEPS).map(
            lambda step: (int(step), self[int(step)]))
