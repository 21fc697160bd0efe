"""Kinematics-preserving skeletal augmentations (paper appendix "Balanced Sampling and Augmentation").

Four on-the-fly augmentations, each a pure function `f(posed, rng, ...) -> Posed` on a `Posed`
clip (canonical skeleton, standardised names, local rotations (T, J, 4) wxyz, root positions
(T, 3), facing pair) with a numpy Generator:

- `remove_joints`: prunes a random subset of leaf joints, preferring short bones (never the root
  or a facing-pair joint). Every surviving joint keeps its exact world transform.
- `add_joints`: splits random bones with a neutral joint (identity local rotation, offset = a
  fraction f of the old bone, the child keeps the remainder (1 - f)). Every original joint keeps
  its exact world transform.
- `pool_joints`: collapses degree-2 joints (one child, not the root, not a facing joint) by
  composing the joint's local transform into its child, as in skeleton pooling. Composition of
  T_j(t) = (R_j(t), o_j) with T_c(t) = (R_c(t), o_c) gives R'_c = R_j R_c and a translation
  o_j + R_j(t) o_c that varies per frame unless R_j is constant, while a `Skeleton` has constant
  offsets. The scheme here uses R'_c(t) = R_j(t) R_c(t) and the constant offset
  o'_c = o_j + mean_t(R_j) o_c, and only pools joints whose rotation stays within
  `max_angle` of its clip mean. Guaranteed invariant (tested): the world rotation of every
  surviving joint is unchanged exactly, and its world position moves by at most
  sum over pooled ancestors j of 2 sin(theta_j / 2) |o_c(j)|, theta_j the largest angle between
  R_j(t) (composed with the pooled links above it in a chain) and its mean; positions are exact (1e-6) when the pooled joints are static over the clip
  (rigid chain links, the common case for degree-2 helper joints).
- `perturb_bone_lengths`: scales every non-root offset by U(low, high); rotations unchanged; the
  root trajectory is shifted by one constant height so that the clip's lowest point stays on the
  ground (feet neither float nor sink).

`augment(record, rng, config)` decodes a `ClipRecord`'s features, applies each augmentation with
its own probability (in the order remove, pool, add, bone length, so that pooling never just
undoes the neutral joints that addition inserts; the paper fixes no probabilities, the defaults
are ours), re-encodes the augmented canonical animation through forward kinematics and checks
decode(encode(x)) against FK; a failed check raises
`AugmentationRejected` (the loader then falls back to the un-augmented clip, see loader.py).
The caller recomputes the descriptors of the returned skeleton (`skeleton.descriptors`, cached by
content hash), so spectral coordinates and graph biases always describe the augmented tree.

Names of added joints: the raw name is "<child>_split" and the standardised name is the split
bone's child's standardised name (the new joint sits on that bone). The augmented clip is
re-canonicalised (`motion.canonicalize`: unit topology diameter, first facing along +z), a
similarity transform, so every skeleton the model sees is diameter-normalised as at inference.
"""
from __future__ import annotations

import dataclasses
import typing

import ml_collections
import numpy as np

from unimate_jax import kinematics, motion, names, rotations
from unimate_jax.animation import Animation
from unimate_jax.errors import UnimateError
from unimate_jax.skeleton import Skeleton

_EPS = 1e-12


class AugmentationRejected(UnimateError):
    """An augmented clip failed the decode(encode(x)) self-consistency check."""


class Posed(typing.NamedTuple):
    """A clip on a canonical skeleton, the unit every augmentation maps to a new one.

    Attributes:
      skeleton: BFS-ordered canonical skeleton (J joints).
      standard_names: J standardised joint names.
      rotations: (T, J, 4) float64 local rotations wxyz.
      root_positions: (T, 3) float64 root trajectory.
      facing: a `names.FacingPair` or a tuple whose first two entries are the (right, left)
        facing-pair joint indices (or None); other fields are carried along unchanged.
    """

    skeleton: Skeleton
    standard_names: tuple
    rotations: np.ndarray
    root_positions: np.ndarray
    facing: object


# --------------------------------------------------------------------------- small helpers
def _facing_joints(facing) -> set[int]:
    return {int(i) for i in _facing_ids(facing) if i is not None}


def _facing_ids(facing) -> tuple:
    if facing is None:
        return (None, None)
    if hasattr(facing, "right"):
        return facing.right, facing.left
    return tuple(facing)[:2]


def _remap_facing(facing, new_of_old: np.ndarray):
    """The same facing object with its joint indices mapped through new_of_old."""
    if facing is None:
        return None
    right, left = (None if i is None else int(new_of_old[int(i)]) for i in _facing_ids(facing))
    if dataclasses.is_dataclass(facing):
        return dataclasses.replace(facing, right=right, left=left)
    if hasattr(facing, "_replace"):
        return facing._replace(right=right, left=left)
    return (right, left) + tuple(facing)[2:]


def as_facing_pair(facing):
    """A `names.FacingPair` from a FacingPair or a (right, left, source[, body_axis]) tuple."""
    if facing is None or isinstance(facing, names.FacingPair):
        return facing
    if hasattr(facing, "right"):
        source = getattr(facing, "source", "")
        return names.FacingPair(facing.right, facing.left, source,
                                bool(getattr(facing, "body_axis", source == "body_axis")))
    items = tuple(facing) + ("",) * 3
    right, left, source = items[:3]
    body_axis = bool(items[3]) if len(tuple(facing)) > 3 else source == "body_axis"
    if right is None or left is None:
        return names.FacingPair(None, None, source or "empty", False)
    return names.FacingPair(int(right), int(left), source, body_axis)


def _mean_quat(q: np.ndarray) -> np.ndarray:
    """(T, 4) -> (4,) chordal mean (signs aligned to the first frame, normalised)."""
    signs = np.where(q @ q[0] < 0.0, -1.0, 1.0)
    m = (q * signs[:, None]).sum(0)
    return m / max(np.linalg.norm(m), _EPS)


def _angle_to(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(T,) geodesic angle between each rotation in q (T, 4) and ref (4,)."""
    r = ref * np.where(q @ ref < 0.0, -1.0, 1.0)[:, None]
    # 4 atan2(|q - r|, |q + r|) is exact near zero, where 2 acos(q.r) loses half the digits.
    return 4.0 * np.arctan2(np.linalg.norm(q - r, axis=-1), np.linalg.norm(q + r, axis=-1))


def _rebuild(parents, offsets, names, end_sites, std_names, rotations, root, facing) -> Posed:
    """Builds a BFS-ordered Posed from per-joint arrays in any tree order."""
    skel, order = Skeleton.from_parents(parents, offsets, names, end_sites)
    new_of_old = np.empty(len(order), np.int64)
    new_of_old[order] = np.arange(len(order))
    return Posed(skel, tuple(std_names[i] for i in order), rotations[:, order],
                 root, _remap_facing(facing, new_of_old))


# --------------------------------------------------------------------------- augmentations
def remove_joints(posed: Posed, rng: np.random.Generator, max_fraction: float = 0.25,
                  min_joints: int = 2) -> Posed:
    """Prunes 1..ceil(max_fraction * #candidates) leaf joints, drawn with weight 1 / bone length.

    Candidates are leaves other than the root and the facing pair. Returns `posed` unchanged when
    there is no candidate or the skeleton would drop below `min_joints`.
    """
    skel = posed.skeleton
    protected = _facing_joints(posed.facing) | {0}
    cand = np.asarray([j for j in skel.leaves if j not in protected], np.int64)
    budget = min(cand.size, skel.num_joints - min_joints)
    if budget <= 0:
        return posed
    k = int(rng.integers(1, max(1, min(budget, int(np.ceil(max_fraction * cand.size)))) + 1))
    length = skel.bone_lengths[cand]
    w = 1.0 / (length + 1e-3 * max(float(length.mean()), _EPS) + _EPS)  # short bones first
    drop = rng.choice(cand, size=k, replace=False, p=w / w.sum())
    keep = np.ones(skel.num_joints, bool)
    keep[drop] = False
    new, kept = skel.prune(keep)
    new_of_old = -np.ones(skel.num_joints, np.int64)
    new_of_old[kept] = np.arange(kept.size)
    return Posed(new, tuple(posed.standard_names[i] for i in kept), posed.rotations[:, kept],
                 posed.root_positions, _remap_facing(posed.facing, new_of_old))


def add_joints(posed: Posed, rng: np.random.Generator, max_fraction: float = 0.25,
               max_joints: int = 128, split: tuple[float, float] = (0.3, 0.7)) -> Posed:
    """Inserts 1..ceil(max_fraction * J) neutral joints, each splitting one random bone.

    The new joint n between parent p and child c gets offset f * o_c (f ~ U(split)), identity
    local rotation, and c keeps (1 - f) * o_c, so FK of every original joint is unchanged.
    At most `max_joints` joints result.
    """
    skel = posed.skeleton
    cand = np.nonzero(skel.bone_lengths > _EPS)[0]
    cand = cand[cand != 0]
    budget = min(cand.size, max_joints - skel.num_joints)
    if budget <= 0:
        return posed
    k = int(rng.integers(1, max(1, min(budget, int(np.ceil(max_fraction * skel.num_joints)))) + 1))
    split_at = rng.choice(cand, size=k, replace=False)
    frac = rng.uniform(split[0], split[1], size=k)
    j0, t = skel.num_joints, posed.rotations.shape[0]
    parents = np.concatenate([skel.parents, np.zeros(k, np.int32)])
    offsets = np.concatenate([skel.offsets, np.zeros((k, 3))])
    names = list(skel.names)
    std = list(posed.standard_names)
    for i, (c, f) in enumerate(zip(split_at, frac)):
        n = j0 + i
        parents[n], parents[c] = parents[c], n
        offsets[n], offsets[c] = f * skel.offsets[c], (1.0 - f) * skel.offsets[c]
        names.append(f"{skel.names[c]}_split")
        std.append(posed.standard_names[c])
    identity = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (t, k, 4))
    rotations = np.concatenate([posed.rotations, identity], axis=1)
    return _rebuild(parents, offsets, names, skel.end_sites, std, rotations,
                    posed.root_positions, posed.facing)


def pool_joints(posed: Posed, rng: np.random.Generator, fraction: float = 0.5,
                max_angle: float = np.deg2rad(10.0)) -> Posed:
    """Collapses a random subset (each with prob. `fraction`, at least one) of degree-2 joints.

    A pooled joint j (single child c, parent p) is removed; c is re-parented to p with
    R'_c(t) = R_j(t) R_c(t) and offset o_j + mean(R_j) o_c. Only joints whose (composed) rotation
    stays within `max_angle` of its clip mean are pooled; see the module docstring for the
    exact invariant. Returns `posed` unchanged when no joint qualifies.
    """
    skel = posed.skeleton
    protected = _facing_joints(posed.facing) | {0}
    children = [skel.children(j) for j in range(skel.num_joints)]
    rot = posed.rotations
    cand = [j for j in range(1, skel.num_joints) if len(children[j]) == 1 and j not in protected
            and _angle_to(rot[:, j], _mean_quat(rot[:, j])).max() <= max_angle]
    if not cand:
        return posed
    chosen = [j for j in cand if rng.random() < fraction] or [cand[int(rng.integers(len(cand)))]]
    parents = skel.parents.astype(np.int64).copy()
    offsets = skel.offsets.copy()
    rot = rot.copy()
    removed = np.zeros(skel.num_joints, bool)
    for j in sorted(chosen):  # top-down, so a chain pools into its last link step by step
        mean = _mean_quat(rot[:, j])
        if _angle_to(rot[:, j], mean).max() > max_angle:
            continue  # composed with a pooled parent above, the link now moves too much
        (c,) = children[j]
        offsets[c] = offsets[j] + rotations.quat_apply(mean, offsets[c])
        rot[:, c] = rotations.quat_mul(rot[:, j], rot[:, c])
        parents[c] = parents[j]
        removed[j] = True
    if not removed.any():
        return posed
    kept = np.nonzero(~removed)[0]
    new_of_old = -np.ones(skel.num_joints, np.int64)
    new_of_old[kept] = np.arange(kept.size)
    ends = tuple((int(new_of_old[j]), off) for j, off in skel.end_sites if not removed[j])
    return _rebuild(new_of_old[parents[kept]], offsets[kept], [skel.names[i] for i in kept],
                    ends, [posed.standard_names[i] for i in kept], rot[:, kept],
                    posed.root_positions, _remap_facing(posed.facing, new_of_old))


def perturb_bone_lengths(posed: Posed, rng: np.random.Generator, low: float = 0.9,
                         high: float = 1.1, keep_ground: bool = True) -> Posed:
    """Scales each non-root offset (and each leaf's end site) by its own factor ~ U(low, high).

    Rotations are unchanged. With `keep_ground`, the root trajectory is shifted vertically by one
    constant so that the lowest world height over the clip equals the source's.
    """
    skel = posed.skeleton
    scale = rng.uniform(low, high, size=skel.num_joints)
    scale[0] = 1.0
    ends = tuple((j, tuple(float(v) * scale[j] for v in off)) for j, off in skel.end_sites)
    new = Skeleton(skel.parents, skel.offsets * scale[:, None], skel.names, ends)
    root = posed.root_positions
    if keep_ground and skel.num_joints > 1:
        before = positions_from_rotations(skel, posed.rotations, root)
        after = positions_from_rotations(new, posed.rotations, root)
        root = root + np.array([0.0, before[..., 1].min() - after[..., 1].min(), 0.0])
    return posed._replace(skeleton=new, root_positions=root)


def positions_from_rotations(skel: Skeleton, local_rotations: np.ndarray, root: np.ndarray) -> np.ndarray:
    """(T, J, 3) FK positions of local rotations (T, J, 4) and a root trajectory (T, 3)."""
    translations = np.broadcast_to(skel.offsets, local_rotations.shape[:-1] + (3,)).copy()
    translations[:, 0] = root
    return np.asarray(kinematics.forward_kinematics(skel.parents, local_rotations, translations)[1])


# --------------------------------------------------------------------------- the pipeline step
AUGMENTATIONS = (
    ("remove", remove_joints),
    ("pool", pool_joints),
    ("add", add_joints),
    ("bone_length", perturb_bone_lengths),
)


def default_config():
    """Probabilities and ranges of the four augmentations (an ml_collections ConfigDict)."""
    return ml_collections.ConfigDict(dict(
        p_remove=0.25, remove_max_fraction=0.25,
        p_add=0.25, add_max_fraction=0.25, add_split=(0.3, 0.7),
        p_pool=0.25, pool_fraction=0.5, pool_max_angle_deg=10.0,
        p_bone_length=0.5, bone_length_range=(0.9, 1.1),
        max_joints=128, min_joints=2, fps=30.0, check_tol=1e-4,
    ))


def _kwargs(name: str, config) -> dict:
    if name == "remove":
        return dict(max_fraction=config.remove_max_fraction, min_joints=config.min_joints)
    if name == "add":
        return dict(max_fraction=config.add_max_fraction, max_joints=config.max_joints,
                    split=tuple(config.add_split))
    if name == "pool":
        return dict(fraction=config.pool_fraction, max_angle=np.deg2rad(config.pool_max_angle_deg))
    return dict(low=config.bone_length_range[0], high=config.bone_length_range[1])


def apply_augmentations(posed: Posed, rng: np.random.Generator, config) -> tuple[Posed, list[str]]:
    """Applies each augmentation with its probability `config.p_<name>`; returns (posed, applied)."""
    applied = []
    for name, fn in AUGMENTATIONS:
        # One uniform per augmentation always, so the stream does not depend on earlier outcomes.
        if rng.random() < config.get(f"p_{name}", 0.0):
            out = fn(posed, rng, **_kwargs(name, config))
            if out is not posed:
                applied.append(name)
            posed = out
    return posed, applied


def augment(record, rng: np.random.Generator, config, *, with_facing: bool = False):
    """Augments one `ClipRecord` and re-derives its features.

    Args:
      record: a `unimate_jax.data.shards.ClipRecord` (canonical skeleton, standard names, facing,
        un-normalised features (T, J, 12)).
      rng: numpy Generator (the caller derives it from seed/step/slot for determinism).
      config: see `default_config()`.
      with_facing: also return the facing pair re-indexed to the augmented skeleton.
    Returns:
      (canonical skeleton, standard_names, features (T, J', 12) float32, un-normalised), plus
      the facing pair with `with_facing`; the record's own arrays when no augmentation fired.
    Raises:
      AugmentationRejected when decode(encode(x)) positions differ from FK by more than
      `config.check_tol` (relative to the topology diameter).
    """
    return augment_features(record.skeleton, record.standard_names, record.facing,
                            record.features, rng, config, with_facing=with_facing)


def augment_features(skeleton: Skeleton, standard_names, facing, features, rng, config, *,
                     with_facing: bool = False):
    """`augment` on the parts of a record (e.g. a cropped window of its features)."""
    fps = float(config.get("fps", 30.0))
    source = motion.decode(np.asarray(features), skeleton, fps=fps)
    posed = Posed(skeleton, tuple(standard_names), source.rotations, source.root_positions, facing)
    posed, applied = apply_augmentations(posed, rng, config)
    if not applied:
        out = skeleton, tuple(standard_names), features
        return out + (facing,) if with_facing else out
    anim = Animation(posed.skeleton, posed.rotations, posed.root_positions, fps)
    # Re-canonicalise: unit diameter again and first facing along +z (bone-length changes tilt
    # the pair a little); a similarity transform, so the articulated motion is unchanged.
    can = motion.canonicalize(anim, as_facing_pair(posed.facing), fps=fps)
    out_features = np.asarray(motion.encode(can.animation, can.facing, canonical=False), np.float32)
    check_consistency(can.animation, out_features, tol=config.get("check_tol", 1e-4))
    out = can.animation.skeleton, posed.standard_names, out_features
    return out + (posed.facing,) if with_facing else out


def check_consistency(anim, features: np.ndarray, tol: float) -> float:
    """Max |FK(decode(features)) - FK(anim)| / diameter; raises AugmentationRejected above tol."""
    if not np.all(np.isfinite(features)):
        raise AugmentationRejected("augmented features contain NaN or inf")
    decoded = motion.decode(features, anim.skeleton, fps=anim.fps)
    err = np.abs(np.asarray(kinematics.world_positions(decoded))
                 - np.asarray(kinematics.world_positions(anim))).max()
    scale = max(anim.skeleton.diameter(), _EPS)
    if not err / scale <= tol:
        raise AugmentationRejected(f"augmented clip fails decode(encode(x)): max position error "
                                   f"{err / scale:.2e} of the diameter (tolerance {tol:.0e})")
    return float(err / scale)
