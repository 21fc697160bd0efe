"""What every application holds, and where: the family's frames, and the motions held.

The model generates in a canonical frame anchored at one pose (the clip's first root over the
origin, its facing along +z): `clip_frame` asks the animator's family for the frame anchored at
a frame of a clip, `known_features` for a clip's features in such a frame (the paper family:
`family.frames`, a similarity of the asset's frame; the released family:
`official.representation.clip_anchor`, the official canonical frame anchored at a pose). The
family's decoder maps a generated clip back through the request's frame, so a held pose lands
where it was in the asset's frame, whatever frame of the source it came from.

Anchors: keyframes and in-betweening anchor at the source frame that plays at the clip's frame 0
(the source's own canonical frame when the clip is time-aligned with it), editing at the first
frame of the edited window, expansion at the first overlap frame of the previous segment (so
root position and facing carry over), the rest pose at the rig's rest frame.
"""
from __future__ import annotations

import numpy as np

from unimate_jax import io, kinematics, motion
from unimate_jax import rotations as rot
from unimate_jax.family.frames import FPS
from unimate_jax.animation import Animation
from unimate_jax.errors import UnimateError
from unimate_jax.skeleton import Skeleton



class ApplicationError(UnimateError, ValueError):
    """Bad input to an application: keyframes outside the clip, a motion of another rig, ..."""


def frame_range(clip: Animation, start: int, stop: int) -> Animation:
    """Frames `start` .. `stop - 1` of `clip` (rotations and root path; per-frame local
    translations, which the model's representation does not hold, dropped)."""
    return clip.replace(rotations=clip.rotations[start:stop],
                        root_positions=clip.root_positions[start:stop], local_translations=None)


def known_features(animator, rig, clip: Animation, frame) -> np.ndarray:
    """(T, J, 12) features of a source-frame clip in `frame` (a `clip_frame`), in the layout of
    the animator's family (`Request.known`): the family's own codec."""
    return animator.family.known_features(rig, clip, frame)


def clip_frame(animator, rig, clip: Animation, frame: int = 0):
    """The family's frame anchored at `clip`'s frame `frame` (root at the origin, facing +z)."""
    return animator.family.clip_frame(rig, clip, frame)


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


def held_errors(clip: Animation, reference: Animation, mask, rotations=None) -> dict:
    """How exactly `clip` holds `reference` (same rig, same frames) where `mask` (T, J) is set;
    rotations: optional (J,) bool, the joints whose rotations count (default all).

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
    rot_mask = mask if rotations is None else mask & np.asarray(rotations, bool)[None]
    out = {"rotation": float(angle[rot_mask].max(initial=0.0)),
           "root": float(root[mask[:, 0]].max(initial=0.0)),
           "position": float(dist[full].max(initial=0.0))}
    out.update(root_rel=out["root"] / size, position_rel=out["position"] / size)
    return out
