"""Foot contact: which joints touch the ground, and how much they slide (appendix, foot sliding).

Lengths are in units of the rest-pose root height L (the root's height above the ground plane,
the horizontal plane through the lowest rest-pose joint), so rigs of any size and unit compare.
For a contact joint j at frame t (t = 1 .. T-1), h_jt is its signed height above the ground and
d_jt its horizontal displacement since frame t-1, both in L, the displacement measured per frame
of a 30 FPS clip. A joint is near the ground when h < 0.05 and a near-ground frame skates when
d > 0.025 (GMD's 5 cm / 2.5 cm at a hip height of about one metre).

- skating ratio (Skate, GMD): P[d > 0.025 | h < 0.05] over the contact joints' frames;
- sliding distance (Slide, MANN): mean over near-ground frames of d * (2 - 2^(h / 0.05)), in L
  (the paper's table prints it in units of 10^-2 L, i.e. 100x these values).

Contact joints come from the standardised names (`unimate_jax.names.standardize`): the
distal-most joint of each limb chain whose name has a ground-contact word (Foot, Toe, Ball, Paw,
Hoof, Pastern).
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from unimate_jax.errors import UnimateError

CONTACT_TERMS = ("foot", "toe", "ball", "paw", "hoof", "pastern")
HEIGHT_THRESHOLD = 0.05  # delta_h, in rest root heights
SKATE_THRESHOLD = 0.025  # delta_s, in rest root heights per 30 FPS frame
REFERENCE_FPS = 30.0  # the frame rate the displacement threshold is defined at


class FootContactError(UnimateError, ValueError):
    """Bad foot-contact input: shapes, NaN, contact indices, a non-positive root height."""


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


@dataclasses.dataclass(frozen=True)
class FootContactMetrics:
    """Skate (a ratio), Slide (in L) and the number of near-ground joint-frames behind them.

    Both are NaN when no contact joint comes near the ground (a clip entirely in the air).
    """

    skate: float
    slide: float
    near_ground: int

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def foot_contact_metrics(positions, contact, root_height: float, *, ground: float = 0.0, up: int = 1,
                         fps: float = REFERENCE_FPS, height_threshold: float = HEIGHT_THRESHOLD,
                         skate_threshold: float = SKATE_THRESHOLD) -> FootContactMetrics:
    """Skating ratio and height-weighted sliding distance of one clip (module docstring).

    Args:
      positions: (T, J, 3) world joint positions, T >= 2.
      contact: (C,) contact joint indices (`contact_joints`).
      root_height: L, the rest root height (`rest_root_height`), in the unit of positions.
      ground: ground-plane height along `up` (`ground_height` of the rest pose).
      fps: the clip's frame rate (displacements are measured per 30 FPS frame).
    """
    h, d = heights_and_displacements(positions, contact, root_height, ground=ground, up=up, fps=fps)
    h, d = h[1:], d[1:]  # frame 0 has no displacement of its own
    near = h < height_threshold
    n = int(near.sum())
    if n == 0:
        return FootContactMetrics(float("nan"), float("nan"), 0)
    skate = float((d[near] > skate_threshold).sum()) / n
    # MANN's weight: 1 at the threshold height, 2 on the ground, more below it (penetration).
    weight = 2.0 - np.power(2.0, h[near] / height_threshold)
    slide = float(np.mean(d[near] * weight))
    return FootContactMetrics(skate, slide, n)


def skating_ratio(positions, contact, root_height: float, **kw) -> float:
    """Fraction of near-ground contact-joint frames that skate (`foot_contact_metrics`)."""
    return foot_contact_metrics(positions, contact, root_height, **kw).skate


def sliding_distance(positions, contact, root_height: float, **kw) -> float:
    """Height-weighted horizontal drift per near-ground frame, in L (`foot_contact_metrics`)."""
    return foot_contact_metrics(positions, contact, root_height, **kw).slide


def animation_foot_contact(animation, standard_names: Sequence[str], *, up: int = 1,
                           **kw) -> FootContactMetrics:
    """`foot_contact_metrics` of an `Animation`: contact joints, ground and L from its rest pose."""
    from unimate_jax import kinematics

    skel = animation.skeleton
    contact = contact_joints(standard_names, skel.parents)
    if not contact:
        raise FootContactError("the rig has no contact joints (no Foot/Toe/Ball/Paw/Hoof/Pastern "
                               "joint names); foot contact is undefined for it")
    rest = skel.rest_positions
    return foot_contact_metrics(kinematics.world_positions(animation), contact, rest_root_height(rest, up),
                                ground=ground_height(rest, up), up=up, fps=animation.fps, **kw)


def mean_foot_contact(metrics: Sequence[FootContactMetrics]) -> FootContactMetrics:
    """Average over sequences (the paper's table), skipping clips with no near-ground frame."""
    kept = [m for m in metrics if m.near_ground > 0]
    if not kept:
        return FootContactMetrics(float("nan"), float("nan"), 0)
    return FootContactMetrics(float(np.mean([m.skate for m in kept])), float(np.mean([m.slide for m in kept])),
                              int(sum(m.near_ground for m in kept)))
