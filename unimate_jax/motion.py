"""Motion canonicalisation and the 12-D per-joint motion features (paper Sec. 3.1, Sec. 4, Alg. 1).

Canonical frame: 30 FPS, y up, lengths divided by the topology diameter, the first root at the
origin in x/z (height kept), the first-frame facing direction along +z.

How the canonical clip is built from a source clip (`canonicalize`):
  1. resample to `fps` (slerp rotations, lerp translations);
  2. per-frame local translations (BVH position channels on non-root joints, which Truebones
     has on every joint and which can differ from OFFSET) are not part of the paper's
     representation: the skeleton offsets become the per-joint mean local translation over the
     clip and the per-frame translations are dropped, so the canonical clip is exactly
     representable by rotations + root trajectory (what the features encode);
  3. up axis: a z-up source is turned into y-up by a fixed rotation G about x that is applied to
     the whole clip *and* the rest pose (offsets rotated, every local rotation conjugated
     G R G^T), so the canonical rest pose stands y-up;
  4. scale: offsets, end sites and root trajectory are divided by `skeleton.diameter()`;
  5. yaw + translation are applied to the root only (root rotation Y R_0, root position
     Y p + t): the rest pose and every other local rotation are untouched, so one rig's
     canonical skeleton is the same for all of its clips (and at inference time).
  Altogether world points map as p_canon = Y (s G p_src) + t (`CanonicalTransform`).

Features (`encode`), per frame t and joint j, m = [p (3), r (6), v (3)]:
  p: root: global root position. Non-root: (x, z) relative to the root rotated by the inverse
     per-frame facing yaw (so the facing direction is +z), y = world height.
  r: 6-D ([col0, col1], see `rotations`) of the local rotation (= rotation relative to the
     identity rest pose); the root's is its global rotation.
  v: world-frame velocity of the global joint positions as plain per-frame differences
     p_{t+1} - p_t at the canonical frame rate (units of diameter per frame, not per second); the
     last frame repeats the previous velocity (zero for one-frame clips).
`decode` inverts the features using r and the root p only (rotations + root trajectory + FK with
the skeleton offsets); non-root p and v are redundant and serve the model and its losses.

Paper note: the inference paragraph of the appendix speaks of "integrating the yaw-canonical root
velocities", while Sec. 3.1 says the root keeps its global position; we follow Sec. 3.1 for the
feature (the root feature is the global position, so decoding an encoded clip needs no
integration and cannot drift), and `root_trajectory` offers both readings for generated clips
("position", "velocity", "hybrid": x/z integrated, y from the position channel) and "fused", the
least-squares path that agrees with both (the default for generated clips: the position channel
of a sample jitters, the integrated velocities drift).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from typing import Iterable

import numpy as np
import scipy.linalg

from unimate_jax import kinematics, names
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_json
from unimate_jax.skeleton import Skeleton

FEATURE_DIM = 12
POS, ROT, VEL = slice(0, 3), slice(3, 9), slice(9, 12)
UP_AXES = ("y", "z")
_DEGENERATE = 1e-9  # squared xz length below which a facing vector has no direction


class MotionError(UnimateError, ValueError):
    """Bad motion input: wrong feature shapes, invalid facing pair, unreadable statistics."""


# ----------------------------------------------------------------------------- resampling
def resample(animation: Animation, fps: float = 30.0) -> Animation:
    """Resamples a clip to `fps` over the same duration (slerp rotations, lerp translations).

    Frames land at k / fps for k = 0 .. floor(duration * fps); the clip is returned unchanged
    when its rate already matches.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise MotionError(f"target fps must be positive, got {fps}")
    src = float(animation.fps)
    if abs(src - fps) <= 1e-9 * fps:
        return animation
    t = animation.num_frames
    n = int(math.floor((t - 1) * fps / src + 1e-6)) + 1
    s = np.arange(n) * (src / fps)
    i0 = np.minimum(np.floor(s).astype(np.int64), t - 1)
    i1 = np.minimum(i0 + 1, t - 1)
    a = s - i0
    rots = rot.quat_slerp(animation.rotations[i0], animation.rotations[i1], a[:, None])

    def lerp(x):
        w = a.reshape((-1,) + (1,) * (x.ndim - 1))
        return x[i0] * (1.0 - w) + x[i1] * w

    local = None if animation.local_translations is None else lerp(animation.local_translations)
    return animation.replace(rotations=rots, root_positions=lerp(animation.root_positions),
                             local_translations=local, fps=float(fps))


# ----------------------------------------------------------------------------- facing
def _check_pair(facing, num_joints: int):
    if facing is None:
        return None
    right, left = getattr(facing, "right", None), getattr(facing, "left", None)
    if right is None or left is None:
        return None  # an empty pair: rigs without a lateral axis
    for side, idx in (("right", right), ("left", left)):
        if not (isinstance(idx, (int, np.integer)) and 0 <= idx < num_joints):
            raise MotionError(f"facing pair {side} joint {idx!r} is not an index in [0, {num_joints})")
    if right == left:
        raise MotionError(f"facing pair uses joint {right} on both sides")
    return int(right), int(left), bool(getattr(facing, "body_axis", False))


def pair_direction(world_pos: np.ndarray, facing) -> np.ndarray:
    """(..., 3) un-normalised horizontal facing vector from a facing pair (zeros for no pair).

    Lateral pair: f = proj_xz(e_y x (p_right - p_left)) (a y-up human facing +z has its right
    hip at -x, so f points to +z). Body axis (head, tail): f = proj_xz(p_head - p_tail).
    """
    pair = _check_pair(facing, world_pos.shape[-2])
    if pair is None:
        return np.zeros(world_pos.shape[:-2] + (3,))
    right, left, body_axis = pair
    d = world_pos[..., right, :] - world_pos[..., left, :]
    if body_axis:
        f = d * np.array([1.0, 0.0, 1.0])
    else:  # e_y x d = (d_z, 0, -d_x)
        f = np.stack([d[..., 2], np.zeros_like(d[..., 0]), -d[..., 0]], axis=-1)
    return f


def root_direction(world_rot: np.ndarray) -> np.ndarray:
    """(..., 3) the root's rotated +z axis projected to xz ((..., J, 3, 3) world rotations in)."""
    return world_rot[..., 0, :, 2] * np.array([1.0, 0.0, 1.0])


def facing_headings(world_rot: np.ndarray, world_pos: np.ndarray, facing) -> np.ndarray:
    """(T,) per-frame heading angle atan2(f_x, f_z) in radians (0 = facing +z).

    Uses the facing pair; frames where it has no horizontal direction (and empty pairs) fall
    back to the root's heading, and to 0 where that is vertical too.
    """
    f = pair_direction(world_pos, facing)
    bad = np.sum(f * f, axis=-1) < _DEGENERATE
    f = np.where(bad[..., None], root_direction(world_rot), f)
    bad = np.sum(f * f, axis=-1) < _DEGENERATE
    f = np.where(bad[..., None], np.array([0.0, 0.0, 1.0]), f)
    return np.arctan2(f[..., 0], f[..., 2])


def resolve_facing(skeleton: Skeleton):
    """The facing pair of a rig from its joint names (appendix rules, `unimate_jax.names`)."""
    raw = list(skeleton.names)
    return names.facing_pair(names.standardize(raw), raw)


# ----------------------------------------------------------------------------- canonicalisation
def up_rotation(up_axis: str) -> np.ndarray:
    """(3, 3) rotation taking the source up axis to +y ("z": +z -> +y, +y -> -z)."""
    if up_axis == "y":
        return np.eye(3)
    if up_axis == "z":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    raise MotionError(f"unknown up axis {up_axis!r}; expected one of {', '.join(UP_AXES)}")


def _yaw_matrix(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclasses.dataclass(frozen=True)
class CanonicalTransform:
    """The similarity p_canon = Y(yaw) (scale * G p_src) + translation.

    Attributes:
      up: (3, 3) G, source up axis -> +y (applied to the rest pose too).
      scale: 1 / topology diameter (1 for a single joint or zero-length bones).
      yaw: radians about +y applied to the root (turns the first facing to +z).
      translation: (3,) added after the rotation (x/z of the first root to 0, y = 0).
    """

    up: np.ndarray
    scale: float
    yaw: float
    translation: np.ndarray

    def apply(self, points) -> np.ndarray:
        """(..., 3) source world points -> canonical."""
        return (self.scale * np.asarray(points) @ (_yaw_matrix(self.yaw) @ self.up).T
                + self.translation)

    def invert(self, points) -> np.ndarray:
        """(..., 3) canonical world points -> source."""
        return ((np.asarray(points) - self.translation) @ (_yaw_matrix(self.yaw) @ self.up)
                / self.scale)


@dataclasses.dataclass(frozen=True, eq=False)
class Canonical:
    """A canonicalised clip.

    Attributes:
      animation: the canonical `Animation` (fps, y-up, unit diameter, no local translations).
      transform: the applied `CanonicalTransform`.
      facing: the facing pair used (None or an empty pair: no yaw was applied).
      source_fps: the frame rate before resampling.
    """

    animation: Animation
    transform: CanonicalTransform
    facing: object
    source_fps: float

    def to_source(self, animation: Animation | None = None,
                  skeleton: Skeleton | None = None) -> Animation:
        """Maps a canonical-frame clip (default: `self.animation`) back to the source frame.

        `skeleton` (same joints, source units) replaces the inverse-mapped canonical skeleton,
        e.g. to drive the original rig. The frame rate stays the canonical one.
        """
        anim = self.animation if animation is None else animation
        tf = self.transform
        g = tf.up
        skel = anim.skeleton
        if skeleton is None:
            skel = _conjugate_skeleton(skel, g.T).scaled(1.0 / tf.scale)
        elif skeleton.num_joints != skel.num_joints:
            raise MotionError(f"skeleton has {skeleton.num_joints} joints, the clip {skel.num_joints}")
        else:
            skel = skeleton
        gq = rot.matrix_to_quat(g.T)
        root_q = rot.quat_mul(rot.yaw_quat(np.asarray(-tf.yaw)), anim.rotations[:, 0])
        rots = anim.rotations.copy()
        rots[:, 0] = root_q
        rots = rot.quat_mul(rot.quat_mul(gq, rots), rot.quat_conj(gq))
        local = anim.local_translations
        if local is not None:
            local = local @ g / tf.scale  # rows are G^T t
        return Animation(skel, rot.quat_standardize(rots), tf.invert(anim.root_positions),
                         anim.fps, local, anim.name)


def _conjugate_skeleton(skeleton: Skeleton, g: np.ndarray) -> Skeleton:
    """The rest pose rotated by g (offsets and end sites)."""
    ends = tuple((j, tuple(float(v) for v in g @ np.asarray(off))) for j, off in skeleton.end_sites)
    return dataclasses.replace(skeleton, offsets=skeleton.offsets @ g.T, end_sites=ends)


def canonical_skeleton(skeleton: Skeleton, up_axis: str = "y") -> tuple[Skeleton, float]:
    """A rig's rest pose in the canonical frame (y-up, unit diameter) and the applied scale.

    This is the skeleton-level part of `canonicalize`, for rigs without motion (inference).
    """
    g = up_rotation(up_axis)
    skel = _conjugate_skeleton(skeleton, g)
    diameter = skel.diameter()
    scale = 1.0 / diameter if diameter > 1e-12 else 1.0
    skel = skel.scaled(scale)
    # The rest pose stands over the origin like the first frame does, so the rest-position
    # descriptors do not depend on where the rig was modelled (only the height is kept).
    offsets = skel.offsets.copy()
    offsets[0, [0, 2]] = 0.0
    return skel.with_offsets(offsets), scale


def canonicalize(animation: Animation, facing=None, up_axis: str = "y",
                 fps: float = 30.0) -> Canonical:
    """Maps a clip to the canonical frame (see the module docstring for the exact steps).

    Args:
      animation: the source clip.
      facing: a `names.FacingPair` (right, left, body_axis); None resolves it from the joint
        names; an empty pair (right/left None) applies no yaw.
      up_axis: the source's up axis, "y" or "z".
      fps: the canonical frame rate.
    Returns:
      `Canonical` with the canonical animation and the applied transform.
    """
    g = up_rotation(up_axis)
    if facing is None:
        facing = resolve_facing(animation.skeleton)
    _check_pair(facing, animation.num_joints)
    source_fps = float(animation.fps)
    anim = resample(animation, fps)
    skel = anim.skeleton
    if anim.local_translations is not None:
        offsets = skel.offsets.copy()
        offsets[1:] = anim.local_translations[:, 1:].mean(axis=0)
        skel = skel.with_offsets(offsets)
    skel, scale = canonical_skeleton(skel, up_axis)
    gq = rot.matrix_to_quat(g)
    rots = rot.quat_mul(rot.quat_mul(gq, anim.rotations), rot.quat_conj(gq))
    root = scale * anim.root_positions @ g.T
    scaled = Animation(skel, rots, root, anim.fps, None, anim.name)
    world_rot, world_pos = kinematics.world_transforms(scaled.replace(
        rotations=rots[:1], root_positions=root[:1]))
    f = pair_direction(world_pos[0], facing)
    yaw = 0.0 if float(f @ f) < _DEGENERATE else -math.atan2(f[0], f[2])
    root = root @ _yaw_matrix(yaw).T
    translation = np.array([-root[0, 0], 0.0, -root[0, 2]])
    rots = rots.copy()
    rots[:, 0] = rot.quat_mul(rot.yaw_quat(np.asarray(yaw)), rots[:, 0])
    out = scaled.replace(rotations=rot.quat_standardize(rots), root_positions=root + translation)
    return Canonical(out, CanonicalTransform(g, scale, yaw, translation), facing, source_fps)


# ----------------------------------------------------------------------------- features
def encode(animation: Animation, facing=None, canonical: bool = True) -> np.ndarray:
    """The (T, J, 12) motion features [p, r, v] of a clip (module docstring for the layout).

    Args:
      animation: the clip; canonicalised first unless `canonical=False` (already canonical).
      facing: facing pair for canonicalisation and the per-frame facing frame; None resolves it
        from the joint names.
      canonical: whether to canonicalise first.
    """
    if canonical:
        can = canonicalize(animation, facing)
        animation, facing = can.animation, can.facing
    elif facing is None:
        facing = resolve_facing(animation.skeleton)
    world_rot, world_pos = kinematics.world_transforms(animation)
    t, j = animation.num_frames, animation.num_joints
    heading = facing_headings(world_rot, world_pos, facing)  # (T,)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    rel = world_pos - world_pos[:, :1]
    pos = np.stack([c * rel[..., 0] - s * rel[..., 2], world_pos[..., 1],
                    s * rel[..., 0] + c * rel[..., 2]], axis=-1)
    pos[:, 0] = world_pos[:, 0]
    r6 = rot.quat_to_rot6d(animation.rotations)
    vel = np.zeros_like(world_pos)
    if t > 1:
        vel[:-1] = world_pos[1:] - world_pos[:-1]
        vel[-1] = vel[-2]
    out = np.concatenate([pos, r6, vel], axis=-1)
    assert out.shape == (t, j, FEATURE_DIM)
    return out


def _check_features(features, num_joints: int | None = None):
    shape = tuple(features.shape)
    if len(shape) < 2 or shape[-1] != FEATURE_DIM or (num_joints is not None and shape[-2] != num_joints):
        want = f"(..., {num_joints if num_joints is not None else 'J'}, {FEATURE_DIM})"
        raise MotionError(f"motion features have shape {shape}, expected {want}")


ROOT_TRAJECTORIES = ("position", "velocity", "hybrid", "fused")
# "fused": weight of the velocity residuals against the position residuals. Positions then fix
# only what varies slower than about 2 pi sqrt(100) ~ 60 frames (the drift); velocities shape
# the rest. Measured on the bundled model (demo fox, CFG 3): the root's frame-to-frame second
# difference drops 16-56x from "position", and walks do not overshoot as with "velocity".
ROOT_FUSION_WEIGHT = 100.0


def root_trajectory(features, mode: str = "position") -> np.ndarray:
    """(T, 3) root positions from (T, J, 12) features.

    "position": the root's global position channels (Sec. 3.1; exact on encoded clips).
    "velocity": frame 0's position plus the running sum of the root velocity channels (the
      appendix's inference paragraph); for generated clips it is smooth where the positions jitter.
    "hybrid": horizontal (x, z) from the velocities, height (y) from the positions, so a
      trajectory cannot drift vertically through the ground.
    "fused": argmin_p sum_t |p_t - pos_t|^2 + w sum_t |p_{t+1} - p_t - vel_t|^2 with
      w = ROOT_FUSION_WEIGHT (one tridiagonal solve per axis): both channels read as noisy
      measurements of one path, the velocities trusted w times more.
    All agree on encoded clips (velocities are differences of positions).
    """
    f = np.asarray(features, dtype=np.float64)
    pos = f[:, 0, POS].copy()
    if mode == "position":
        return pos
    if mode not in ROOT_TRAJECTORIES:
        raise MotionError(f"unknown root trajectory {mode!r}; expected one of {', '.join(ROOT_TRAJECTORIES)}")
    if mode == "fused":
        return _fused_root(pos, f[:-1, 0, VEL], ROOT_FUSION_WEIGHT)
    integrated = pos[0] + np.concatenate([np.zeros((1, 3)), np.cumsum(f[:-1, 0, VEL], axis=0)])
    if mode == "hybrid":
        integrated[:, 1] = pos[:, 1]
    return integrated


def _fused_root(pos: np.ndarray, vel: np.ndarray, weight: float) -> np.ndarray:
    """(T, 3) least-squares path from (T, 3) positions and (T-1, 3) per-frame velocities.

    The normal equations (I + w D^T D) p = pos + w D^T vel, D the (T-1, T) forward difference,
    are symmetric positive definite and tridiagonal: one banded Cholesky solve.
    """
    t = pos.shape[0]
    if t < 2:
        return pos
    diag = np.full(t, 1.0 + 2.0 * weight)
    diag[[0, -1]] = 1.0 + weight
    bands = np.stack([np.concatenate([[0.0], np.full(t - 1, -weight)]), diag])  # upper form
    rhs = pos.copy()
    rhs[:-1] -= weight * vel  # D^T vel: -vel_t at t, +vel_{t-1} at t
    rhs[1:] += weight * vel
    return scipy.linalg.solveh_banded(bands, rhs)


def decode(features, skeleton: Skeleton, fps: float = 30.0, name: str = "",
           root: str = "position") -> Animation:
    """(T, J, 12) features -> `Animation`: 6-D rotations (re-orthonormalised) + root positions
    (`root_trajectory(features, root)`)."""
    features = np.asarray(features, dtype=np.float64)
    _check_features(features, skeleton.num_joints)
    if features.ndim != 3:
        raise MotionError(f"decode takes one clip (T, J, 12), got shape {features.shape}")
    if not np.all(np.isfinite(features)):
        raise MotionError("motion features contain NaN or inf")
    rots = rot.rot6d_to_quat(features[..., ROT])
    return Animation(skeleton, rots, root_trajectory(features, root), fps, None, name)


def features_to_positions(features, parents, offsets):
    """(..., T, J, 12) features -> (..., T, J, 3) FK world positions (numpy or jnp, jit-able).

    The array-generic twin of `decode` + `world_positions`, for losses and metrics.
    """
    xp = rot.array_module(features)
    _check_features(features)
    mats = rot.rot6d_to_matrix(features[..., ROT])
    offsets = xp.asarray(offsets, dtype=mats.dtype)
    j = offsets.shape[0]
    trans = xp.broadcast_to(offsets, features.shape[:-2] + (j, 3))
    is_root = (np.arange(j) == 0)[:, None]
    trans = xp.where(is_root, features[..., :1, POS], trans)
    _, pos = kinematics.forward_kinematics(parents, mats, trans)
    return pos


# ----------------------------------------------------------------------------- statistics
_STAT_FIELDS = ("root_mean", "root_std", "joint_mean", "joint_std")


@dataclasses.dataclass(frozen=True, eq=False)
class FeatureStats:
    """Dataset-level feature statistics: one (12,) mean/std for the root, one for non-roots.

    Attributes:
      root_mean, root_std: (12,) over joint 0 of every frame of every clip.
      joint_mean, joint_std: (12,) over all other joints.
      eps: the floor applied to the stds.
    """

    root_mean: np.ndarray
    root_std: np.ndarray
    joint_mean: np.ndarray
    joint_std: np.ndarray
    eps: float = 1e-5

    def __post_init__(self):
        for field in _STAT_FIELDS:
            v = np.asarray(getattr(self, field), dtype=np.float64)
            if v.shape != (FEATURE_DIM,) or not np.all(np.isfinite(v)):
                raise MotionError(f"FeatureStats.{field} must be {FEATURE_DIM} finite numbers, "
                                  f"got shape {v.shape}")
            if field.endswith("std"):
                v = np.maximum(v, self.eps)
            object.__setattr__(self, field, v)

    @classmethod
    def compute(cls, features: Iterable, eps: float = 1e-5) -> "FeatureStats":
        """Streams over (T, J, 12) clips of any T and J (Chan's parallel mean/variance merge)."""
        acc = {"root": [0, np.zeros(FEATURE_DIM), np.zeros(FEATURE_DIM)],
               "joint": [0, np.zeros(FEATURE_DIM), np.zeros(FEATURE_DIM)]}

        def merge(key, x):
            n_b = x.shape[0]
            if n_b == 0:
                return
            mean_b = x.mean(axis=0)
            m2_b = ((x - mean_b) ** 2).sum(axis=0)
            n_a, mean_a, m2_a = acc[key]
            n = n_a + n_b
            delta = mean_b - mean_a
            acc[key] = [n, mean_a + delta * (n_b / n), m2_a + m2_b + delta ** 2 * (n_a * n_b / n)]

        for i, clip in enumerate(features):
            x = np.asarray(clip, dtype=np.float64)
            if x.ndim != 3 or x.shape[-1] != FEATURE_DIM:
                raise MotionError(f"clip {i}: features have shape {x.shape}, expected (T, J, {FEATURE_DIM})")
            if not np.all(np.isfinite(x)):
                raise MotionError(f"clip {i}: features contain NaN or inf")
            merge("root", x[:, 0])
            merge("joint", x[:, 1:].reshape(-1, FEATURE_DIM))
        if acc["root"][0] == 0:
            raise MotionError("no frames to compute feature statistics from")
        out = {}
        for key in ("root", "joint"):
            n, mean, m2 = acc[key]
            out[key + "_mean"] = mean if n else np.zeros(FEATURE_DIM)
            out[key + "_std"] = np.sqrt(m2 / n) if n else np.ones(FEATURE_DIM)
        return cls(eps=eps, **out)

    def _per_joint(self, x, xp):
        j = x.shape[-2]
        is_root = (np.arange(j) == 0)[:, None]
        mean = np.where(is_root, self.root_mean, self.joint_mean)
        std = np.where(is_root, self.root_std, self.joint_std)
        return xp.asarray(mean, dtype=x.dtype), xp.asarray(std, dtype=x.dtype)

    def normalize(self, x, joint_mask=None):
        """(..., J, 12) -> (x - mean) / std (joint 0 with the root stats); masked joints -> 0."""
        xp = rot.array_module(x, joint_mask)
        x = rot._float(x, xp)
        _check_features(x)
        mean, std = self._per_joint(x, xp)
        y = (x - mean) / std
        if joint_mask is not None:
            y = xp.where(xp.asarray(joint_mask, dtype=bool)[..., None], y, xp.zeros_like(y))
        return y

    def denormalize(self, x, joint_mask=None):
        """Inverse of `normalize`: (..., J, 12) -> x * std + mean; masked joints -> 0."""
        xp = rot.array_module(x, joint_mask)
        x = rot._float(x, xp)
        _check_features(x)
        mean, std = self._per_joint(x, xp)
        y = x * std + mean
        if joint_mask is not None:
            y = xp.where(xp.asarray(joint_mask, dtype=bool)[..., None], y, xp.zeros_like(y))
        return y

    def to_dict(self) -> dict:
        out = {f: [float(v) for v in getattr(self, f)] for f in _STAT_FIELDS}
        out["eps"] = float(self.eps)
        return out

    @classmethod
    def from_dict(cls, d: dict, source: str = "feature statistics") -> "FeatureStats":
        if not isinstance(d, dict):
            raise MotionError(f"{source}: expected a JSON object, got {type(d).__name__}")
        missing = [f for f in _STAT_FIELDS if f not in d]
        if missing:
            raise MotionError(f"{source}: missing field {missing[0]!r}")
        try:
            values = {f: np.asarray(d[f], dtype=np.float64) for f in _STAT_FIELDS}
            eps = float(d.get("eps", 1e-5))
        except (TypeError, ValueError) as e:
            raise MotionError(f"{source}: non-numeric statistics ({e})") from None
        try:
            return cls(eps=eps, **values)
        except MotionError as e:
            raise MotionError(f"{source}: {e}") from None

    def save(self, path) -> None:
        """Writes JSON atomically (temp file in the same folder + os.replace)."""
        atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path) -> "FeatureStats":
        path = os.fspath(path)
        try:
            with open(path) as f:
                d = json.load(f)
        except FileNotFoundError:
            raise MotionError(f"{path}: feature statistics file not found") from None
        except json.JSONDecodeError as e:
            raise MotionError(f"{path}: invalid JSON at line {e.lineno}: {e.msg}") from None
        return cls.from_dict(d, source=path)
