"""Post-processes on decoded clips (numpy; no JAX at import)."""
from unimate_jax.post.foot_lock import (ContactSegment, FootLockError, FootLockInfo, FootLockReport, contact_joints,
                                        foot_lock, lock_and_measure)
from unimate_jax.post.ground import clamp_to_ground

__all__ = ["ContactSegment", "FootLockError", "FootLockInfo", "FootLockReport", "clamp_to_ground",
           "contact_joints", "foot_lock", "lock_and_measure"]
