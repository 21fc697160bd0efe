"""Contact detection: which joints touch the ground, and their heights and drift (appendix).

One place for the contact joints and thresholds that foot locking (`post.foot_lock`) and the
foot-sliding metrics (`metrics.foot_contact`) both use.

Lengths are in units of the rest-pose root height L (the root's height above the ground plane,
the horizontal plane through the lowest rest-pose joint), so rigs of any size and unit compare.
For a contact joint j at frame t (t = 1 .. T-1), h_jt is its signed height above the ground and
d_jt its horizontal displacement since frame t-1, both in L, the displacement measured per frame
of a 30 FPS clip. A joint is near the ground when h < 0.05 and a near-ground frame skates when
d > 0.025 (GMD's 5 cm / 2.5 cm at a hip height of about one metre).

Contact joints come from the standardised names (`unimate_jax.names.standardize`): the
distal-most joint of each limb chain whose name has a ground-contact word (Foot, Toe, Ball, Paw,
Hoof, Pastern).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from unimate_jax.errors import UnimateError

CONTACT_TERMS = ("foot", "toe", "ball", "paw", "hoof", "pastern")
HEIGHT_THRESHOLD = 0.05  # delta_h, in rest root heights
SKATE_THRESHOLD = 0.025  # delta_s, in rest root heights per 30 FPS frame
REFERENCE_FPS = 30.0  # the frame rate the displacement threshold is defined at


class FootContactError(UnimateError, ValueError):
    """Bad contact input: shapes, NaN, contact indices, a non-positive root height."""


def _is_contact_name(name: str) -> bool:
    # Whole words, so 'Eyeball' or 'Football' are not feet; a plural 's' is allowed ('Toes').
    for word in name.lower().replace("_", " ").split():
        if word in CONTACT_TERMS or (word.endswith("s") and word[:-1] in CONTACT_TERMS):
            return True
    return False


def contact_joints(standard_names: Sequence[str], parents) -> tuple[int, ...]:
    """Contact joints of a rig: the distal-most contact-named joint of every limb chain.

    A joint qualifies when its standardised name contains a ground-contact word and no joint
    below it does (so a Foot -> Toe chain contributes its Toe, and a limb has one contact joint,
    never two nested ones that would fight over the same IK chain).

    Args:
      standard_names: J standardised joint names (`names.standardize`).
      parents: (J,) BFS parents (parents[0] == 0).
    Returns:
      sorted joint indices (empty for rigs without feet: snakes, fish, robot arms).
    """
    parents = np.asarray(parents, dtype=np.int64)
    j = parents.shape[0]
    if len(standard_names) != j:
        raise FootContactError(f"got {len(standard_names)} joint names for {j} joints")
    named = np.array([_is_contact_name(str(n)) for n in standard_names], dtype=bool)
    below = np.zeros(j, dtype=bool)  # some strict descendant is contact-named
    for i in range(j - 1, 0, -1):  # BFS order: children come after their parents
        if named[i] or below[i]:
            below[parents[i]] = True
    return tuple(int(i) for i in np.nonzero(named & ~below)[0])


def ground_height(rest_positions, up: int = 1) -> float:
    """Height of the ground plane: the lowest rest-pose joint along `up`."""
    rest = np.asarray(rest_positions, dtype=np.float64)
    return float(rest[:, up].min())


def rest_root_height(rest_positions, up: int = 1) -> float:
    """The length unit L: the rest-pose root height above the ground plane.

    Game rigs often put a 'Root' joint on the floor with the pelvis above it; their L would be
    zero, so when the root lies on the ground (within 1% of the rest pose's vertical extent) the
    first joint in BFS order above that level stands in for it. 0.0 for a flat rest pose.
    """
    rest = np.asarray(rest_positions, dtype=np.float64)
    height = rest[:, up] - ground_height(rest, up)
    extent = float(height.max())
    if extent <= 0.0:
        return 0.0
    above = np.nonzero(height > 0.01 * extent)[0]  # never empty: the top joint is above
    return float(height[above[0]])  # the root itself unless it lies on the ground


def _check(positions, contact, root_height, up):
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3 or pos.shape[0] < 2:
        raise FootContactError(f"positions must be (T >= 2, J, 3), got shape {pos.shape}")
    if not np.isfinite(pos).all():
        raise FootContactError("positions contain NaN or inf values")
    idx = np.asarray(contact, dtype=np.int64).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= pos.shape[1]):
        raise FootContactError(f"contact joint indices {idx.tolist()} outside [0, {pos.shape[1]})")
    if not (np.isfinite(root_height) and root_height > 0):
        raise FootContactError(f"rest root height must be positive, got {root_height}")
    if up not in (0, 1, 2):
        raise FootContactError(f"up must be an axis 0, 1 or 2, got {up}")
    return pos, idx


def heights_and_displacements(positions, contact, root_height: float, *, ground: float = 0.0,
                              up: int = 1, fps: float = REFERENCE_FPS) -> tuple[np.ndarray, np.ndarray]:
    """h and d of the contact joints, in rest root heights.

    Args:
      positions: (T, J, 3) world joint positions.
      contact: (C,) contact joint indices.
      root_height: L, the rest root height (same unit as positions).
      ground: height of the ground plane along `up`.
      fps: the clip's frame rate; d is rescaled to a 30 FPS frame (d * fps / 30) so the
        thresholds keep their meaning at other rates.
    Returns:
      (h (T, C), d (T, C)); d[t] is the displacement from t-1 to t, and d[0] = d[1] (frame 0 has
      no predecessor; repeating the first step lets it be labelled like its neighbour).
    """
    pos, idx = _check(positions, contact, root_height, up)
    p = pos[:, idx]
    horizontal = [a for a in range(3) if a != up]
    h = (p[..., up] - ground) / root_height
    step = np.linalg.norm(np.diff(p[..., horizontal], axis=0), axis=-1) * (fps / REFERENCE_FPS)
    d = np.concatenate([step[:1], step], axis=0) / root_height
    return h, d
