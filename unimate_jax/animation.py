"""The `Animation` container: local joint rotations + root trajectory on a `Skeleton`."""
from __future__ import annotations

import dataclasses

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.skeleton import Skeleton


class AnimationError(UnimateError, ValueError):
    """Inconsistent or non-finite animation data."""


@dataclasses.dataclass(frozen=True, eq=False)
class Animation:
    """A clip on a skeleton.

    Attributes:
      skeleton: the BFS-ordered skeleton (identity rest rotations).
      rotations: (T, J, 4) float64 unit quaternions (w, x, y, z), local rotations relative to the
        rest pose, Hamilton convention, active (x_parent = R x_child).
      root_positions: (T, 3) float64 world position of the root joint.
      fps: frames per second.
      local_translations: optional (T, J, 3) per-frame local translations that replace the rest
        offsets (BVH position channels on non-root joints, glTF translation channels); row 0 is
        ignored (the root uses `root_positions`). None means "the rest offsets".
      name: clip name (file stem), used for captions and reports.
    """

    skeleton: Skeleton
    rotations: np.ndarray
    root_positions: np.ndarray
    fps: float
    local_translations: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        rot = np.asarray(self.rotations, dtype=np.float64)
        root = np.asarray(self.root_positions, dtype=np.float64)
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "root_positions", root)
        j = self.skeleton.num_joints
        if rot.ndim != 3 or rot.shape[1:] != (j, 4):
            raise AnimationError(f"rotations have shape {rot.shape}, expected (T, {j}, 4)")
        t = rot.shape[0]
        if root.shape != (t, 3):
            raise AnimationError(f"root_positions have shape {root.shape}, expected ({t}, 3)")
        if self.local_translations is not None:
            tr = np.asarray(self.local_translations, dtype=np.float64)
            object.__setattr__(self, "local_translations", tr)
            if tr.shape != (t, j, 3):
                raise AnimationError(f"local_translations have shape {tr.shape}, expected ({t}, {j}, 3)")
        if not (np.isfinite(rot).all() and np.isfinite(root).all()
                and (self.local_translations is None or np.isfinite(self.local_translations).all())):
            raise AnimationError("animation contains NaN or inf values")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise AnimationError(f"fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def num_joints(self) -> int:
        return self.skeleton.num_joints

    def translations(self) -> np.ndarray:
        """(T, J, 3) local translation of every joint (root row = root_positions)."""
        if self.local_translations is None:
            tr = np.broadcast_to(self.skeleton.offsets, (self.num_frames, self.num_joints, 3)).copy()
        else:
            tr = self.local_translations.copy()
        tr[:, 0] = self.root_positions
        return tr

    def replace(self, **kw) -> "Animation":
        return dataclasses.replace(self, **kw)


def prune_phantom_joints(skeleton: Skeleton, animations, weights) -> tuple[Skeleton, list, np.ndarray]:
    """Removes zero-weight joints whose whole subtree carries no skin weight (phantom joints:
    helpers, IK targets, end bones of skinned assets). The root is always kept.

    The one implementation behind `RiggedAsset.prune_zero_weight` and curation's phantom stage.

    Args:
      skeleton: the BFS-ordered skeleton.
      animations: clips on `skeleton`.
      weights: (J,) cumulative skinning weight per joint.
    Returns:
      (skeleton, animations on it, kept) with kept[new] = old joint index.
    """
    has = np.asarray(weights, np.float64) > 0.0
    has[0] = True
    for j in range(skeleton.num_joints - 1, 0, -1):  # BFS: children after parents
        if has[j]:
            has[skeleton.parents[j]] = True
    if has.all():
        return skeleton, list(animations), np.arange(skeleton.num_joints)
    new_skel, kept = skeleton.prune(has)
    out = [a.replace(skeleton=new_skel, rotations=a.rotations[:, kept],
                     local_translations=None if a.local_translations is None
                     else a.local_translations[:, kept]) for a in animations]
    return new_skel, out, kept
