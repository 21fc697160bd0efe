"""Joint buckets: the padded joint counts batches are built at (one compiled shape per bucket).

Numpy-free and JAX-free, so configs (`model.config`) and the data loader read the buckets without
importing Flax; the batch builders themselves are `unimate_jax.data.batch`.
"""
from __future__ import annotations

from typing import Sequence

from unimate_jax.errors import UnimateError

# Multiples of 8 up to 64, then of 16: a 41-joint rig runs at 48 joints (not 64), at most 15
# padded joints above 64, and never more than 12 compiled shapes per (batch, frames).
DEFAULT_JOINT_BUCKETS = (8, 16, 24, 32, 40, 48, 56, 64, 80, 96, 112, 128)


class BatchError(UnimateError, ValueError):
    """A batch with a wrong shape or dtype, or a skeleton that fits no joint bucket."""


def joint_bucket(num_joints: int, buckets: Sequence[int] = DEFAULT_JOINT_BUCKETS) -> int:
    """The smallest bucket >= num_joints (one compiled shape per bucket)."""
    for b in sorted(buckets):
        if num_joints <= b:
            return int(b)
    raise BatchError(f"skeleton has {num_joints} joints, more than the largest joint bucket "
                     f"{max(buckets)}; prune it or raise model.joint_buckets")
