"""Post-processes on decoded clips (numpy; no JAX at import)."""
from unimate_jax.post.foot_lock import (ContactSegment, FootLockError, FootLockInfo, FootLockReport, contact_joints,
                                        foot_lock, lock_and_measure)
from unimate_jax.post.ground import (GROUND_RAMP, clamp_to_ground, ground_level, motion_floor,
                                    raise_out_of_floor, rig_ground_level)

__all__ = ["GROUND_RAMP", "ContactSegment", "FootLockError", "FootLockInfo", "FootLockReport", "clamp_to_ground",
           "contact_joints", "foot_lock", "ground_level", "lock_and_measure", "motion_floor",
           "raise_out_of_floor", "rig_ground_level"]
