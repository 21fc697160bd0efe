"""Re-expressing a motion in a generated clip's canonical frame: what every application holds.

The model generates in a canonical frame: y up, lengths in units of the topology diameter, and
(as in training) the clip's first root over the origin with its first facing along +z. That
frame is a similarity of the asset's frame, a `motion.CanonicalTransform`
    p_canon = Y(yaw) (scale * G p_asset) + translation
whose up rotation G and scale are the rig's (`rig.canonical.transform`: the decoder uses the
rig's canonical skeleton), and whose yaw and translation place one chosen pose of the asset's
frame at the origin facing +z (`clip_frame`). A held pose is mapped into that frame exactly as
`canonicalize` maps a training clip (`to_canonical`: rotations conjugated by G, root rotation
pre-multiplied by the yaw, root path through the similarity), encoded (`motion.encode`) and
normalised; the Animator decodes the clip and maps it back with the same transform
(`Canonical.to_source`), which is the exact inverse, so a held pose lands where it was in the
asset's frame (to float64 rounding) whatever frame of the source it came from.

Anchors: keyframes and in-betweening anchor at the source frame that plays at the clip's frame 0
(the source's own canonical frame when the clip is time-aligned with it), editing at the first
frame of the edited window, expansion at the first overlap frame of the previous segment (so
root position and facing carry over), the rest pose at the rig's rest frame.
"""
from __future__ import annotations

import math

import numpy as np

from unimate_jax import io, kinematics, motion
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.errors import UnimateError
from unimate_jax.skeleton import Skeleton

FPS = 30.0
_DEGENERATE = 1e-9  # squared xz length below which a facing vector has no direction (as motion)


class ApplicationError(UnimateError, ValueError):
    """Bad input to an application: keyframes outside the clip, a motion of another rig, ..."""


def _yaw_matrix(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def to_canonical(rig, clip: Animation, transform) -> Animation:
    """A source-frame clip on the rig (30 fps) as a clip on `rig.canonical_skeleton` in the frame
    `transform`; `Canonical(out, transform, ...).to_source(out, skeleton=rig.skeleton)` inverts it."""
    if abs(float(clip.fps) - FPS) > 1e-9 * FPS:
        raise ApplicationError(f"to_canonical takes a {FPS:g} fps clip, got {clip.fps:g} (resample first)")
    gq = rot.matrix_to_quat(transform.up)
    rots = rot.quat_mul(rot.quat_mul(gq, clip.rotations), rot.quat_conj(gq))
    rots[:, 0] = rot.quat_mul(rot.yaw_quat(np.asarray(transform.yaw)), rots[:, 0])
    return Animation(rig.canonical_skeleton, rot.quat_standardize(rots),
                     transform.apply(clip.root_positions), FPS, None, clip.name)


def clip_frame(rig, clip: Animation, frame: int = 0):
    """The canonical frame in which `clip` (source frame, 30 fps) has, at `frame`, its root at
    x = z = 0 and its facing (the rig's facing pair) along +z: `canonicalize`'s construction
    (no yaw for rigs without a facing pair), with the rig's up axis and scale."""
    base = rig.canonical.transform
    plain = motion.CanonicalTransform(base.up, base.scale, 0.0, np.zeros(3))
    one = to_canonical(rig, frame_range(clip, frame, frame + 1), plain)
    _, pos = kinematics.world_transforms(one)
    f = motion.pair_direction(pos[0], rig.facing)
    yaw = 0.0 if float(f @ f) < _DEGENERATE else -math.atan2(f[0], f[2])
    root = _yaw_matrix(yaw) @ one.root_positions[0]
    return motion.CanonicalTransform(base.up, base.scale, yaw, np.array([-root[0], 0.0, -root[2]]))


def frame_range(clip: Animation, start: int, stop: int) -> Animation:
    """Frames `start` .. `stop - 1` of `clip` (rotations and root path; per-frame local
    translations, which the model's representation does not hold, dropped)."""
    return clip.replace(rotations=clip.rotations[start:stop],
                        root_positions=clip.root_positions[start:stop], local_translations=None)


def known_features(animator, rig, clip: Animation, transform) -> np.ndarray:
    """(T, J, 12) float64 normalised features of a source-frame clip in the frame `transform`
    (what `Request.known` holds)."""
    canon = to_canonical(rig, clip, transform)
    return animator.stats.normalize(motion.encode(canon, rig.facing, canonical=False))


def rest_clip(rig, frames: int) -> Animation:
    """`frames` frames of the rig's rest pose (identity rotations, root at its rest offset)."""
    q = np.zeros((frames, rig.num_joints, 4))
    q[..., 0] = 1.0
    return Animation(rig.skeleton, q, np.repeat(rig.skeleton.offsets[:1], frames, 0), FPS, None, "rest")


def load_motion(source, clip=None, what: str = "motion") -> Animation:
    """An `Animation` from a path (.bvh/.glb/.gltf/.fbx), an `io.RiggedAsset` or an `Animation`.

    clip: for files with several animations, a name or an index (default the first one: the
    one `unimate animate` writes, which Blender activates and viewers play)."""
    if isinstance(source, Animation):
        return source
    label = str(source) if not hasattr(source, "animations") else (getattr(source, "name", "") or what)
    asset = io.load(source) if not hasattr(source, "animations") else source
    anims = list(asset.animations)
    if not anims:
        raise ApplicationError(f"{label}: has no animation to take the {what} from")
    if clip is None:
        return anims[0]
    names = [a.name for a in anims]
    if str(clip) in names:
        return anims[names.index(str(clip))]
    try:
        k = int(clip)
    except (TypeError, ValueError):
        k = None
    if k is None or not -len(anims) <= k < len(anims):
        raise ApplicationError(f"{label}: no animation {clip!r}; it has "
                               + ", ".join(f"{i}: {n!r}" for i, n in enumerate(names)))
    return anims[k]


def match_rig(rig, clip: Animation, what: str = "motion") -> Animation:
    """`clip` (resampled to 30 fps) on the rig's skeleton and joint order, matched by raw joint
    names and parents; ApplicationError for a motion of another rig. `rig`: a `Rig`, an
    `io.RiggedAsset` or a `Skeleton`.

    The result holds the clip's rotations and root path on the rig's own rest offsets (per-frame
    local translations are not part of the model's representation and are dropped)."""
    skel, src = (rig if isinstance(rig, Skeleton) else rig.skeleton), clip.skeleton
    mine, theirs = list(skel.names), list(src.names)
    if len(theirs) != len(mine) or sorted(theirs) != sorted(mine):
        missing = [n for n in mine if n not in theirs][:3]
        extra = [n for n in theirs if n not in mine][:3]
        detail = (f"; missing {', '.join(map(repr, missing))}" if missing else "") + \
                 (f"; not in the rig: {', '.join(map(repr, extra))}" if extra else "")
        raise ApplicationError(f"the {what} is for another rig: it has {len(theirs)} joints, the "
                               f"asset {len(mine)}{detail}")
    if len(set(mine)) != len(mine):
        if theirs != mine:
            raise ApplicationError(f"the {what}'s joints are not in the rig's order and the rig's "
                                   "joint names are not unique")
        perm = np.arange(len(mine))
    else:
        index = {n: i for i, n in enumerate(theirs)}
        perm = np.array([index[n] for n in mine])
    parent_names = lambda s, j: s.names[s.parents[j]] if j else None
    bad = [mine[j] for j in range(1, len(mine)) if parent_names(skel, j) != parent_names(src, perm[j])]
    if bad or perm[0] != 0:
        raise ApplicationError(f"the {what} is for another rig: joint {bad[0] if bad else mine[0]!r} "
                               "has another parent")
    clip = motion.resample(clip, FPS)
    return Animation(skel, clip.rotations[:, perm], clip.root_positions, FPS, None, clip.name)


def held_errors(clip: Animation, reference: Animation, mask) -> dict:
    """How exactly `clip` holds `reference` (same rig, same frames) where `mask` (T, J) is set.

    Returns a dict of floats: `rotation` (max geodesic angle in radians over held entries),
    `root` (max root distance over frames whose root is held), `position` (max world-position
    distance over held joints whose ancestors are all held at that frame, FK on the clip's
    skeleton), all three also relative to the rig's topology diameter (`*_rel`, lengths only)."""
    mask = np.asarray(mask, bool)
    if reference.num_frames != clip.num_frames or mask.shape != (clip.num_frames, clip.num_joints):
        raise ApplicationError(f"held_errors: {clip.num_frames} frames, {reference.num_frames} "
                               f"reference frames, mask {mask.shape}")
    ref = Animation(clip.skeleton, reference.rotations, reference.root_positions, clip.fps)
    pa, pb = kinematics.world_positions(clip), kinematics.world_positions(ref)
    d = rot.quat_mul(rot.quat_conj(clip.rotations), ref.rotations)  # stable near zero
    angle = 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
    full = mask.copy()
    parents = clip.skeleton.parents
    for j in range(1, clip.num_joints):
        full[:, j] &= full[:, parents[j]]
    dist = np.linalg.norm(pa - pb, axis=-1)
    root = np.linalg.norm(clip.root_positions - ref.root_positions, axis=-1)
    size = max(clip.skeleton.diameter(), 1e-12)
    out = {"rotation": float(angle[mask].max(initial=0.0)),
           "root": float(root[mask[:, 0]].max(initial=0.0)),
           "position": float(dist[full].max(initial=0.0))}
    out.update(root_rel=out["root"] / size, position_rel=out["position"] / size)
    return out
