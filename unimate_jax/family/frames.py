"""The paper family's canonical frames: re-expressing a motion in a generated clip's frame.

The model generates in a canonical frame: y up, lengths in units of the topology diameter, and
(as in training) the clip's first root over the origin with its first facing along +z. That
frame is a similarity of the asset's frame, a `motion.CanonicalTransform`
    p_canon = Y(yaw) (scale * G p_asset) + translation
whose up rotation G and scale are the rig's (`rig.canonical.transform`: the decoder uses the
rig's canonical skeleton), and whose yaw and translation place one chosen pose of the asset's
frame at the origin facing +z (`clip_frame`). A held pose is mapped into that frame exactly as
`canonicalize` maps a training clip (`to_canonical`: rotations conjugated by G, root rotation
pre-multiplied by the yaw, root path through the similarity), encoded (`motion.encode`) and
normalised (`known_features`); the decoder maps the clip back with the same transform
(`Canonical.to_source`), which is the exact inverse, so a held pose lands where it was in the
asset's frame (to float64 rounding) whatever frame of the source it came from.
(The released family's frames: `official.representation.clip_anchor`.)
"""
from __future__ import annotations

import math

import numpy as np

from unimate_jax import kinematics, motion
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.family.request import AnimateError

FPS = 30.0
_DEGENERATE = 1e-9  # squared xz length below which a facing vector has no direction (as motion)


def _yaw_matrix(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def to_canonical(rig, clip: Animation, transform) -> Animation:
    """A source-frame clip on the rig (30 fps) as a clip on `rig.canonical_skeleton` in the frame
    `transform`; `Canonical(out, transform, ...).to_source(out, skeleton=rig.skeleton)` inverts it."""
    if abs(float(clip.fps) - FPS) > 1e-9 * FPS:
        raise AnimateError(f"to_canonical takes a {FPS:g} fps clip, got {clip.fps:g} (resample first)")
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
    one = to_canonical(rig, clip.replace(rotations=clip.rotations[frame:frame + 1],
                                         root_positions=clip.root_positions[frame:frame + 1],
                                         local_translations=None), plain)
    _, pos = kinematics.world_transforms(one)
    f = motion.pair_direction(pos[0], rig.facing)
    yaw = 0.0 if float(f @ f) < _DEGENERATE else -math.atan2(f[0], f[2])
    root = _yaw_matrix(yaw) @ one.root_positions[0]
    return motion.CanonicalTransform(base.up, base.scale, yaw, np.array([-root[0], 0.0, -root[2]]))


def known_features(stats, rig, clip: Animation, transform) -> np.ndarray:
    """(T, J, 12) float64 features of a source-frame clip in the frame `transform`, normalised
    with `stats` (what `Request.known` holds)."""
    canon = to_canonical(rig, clip, transform)
    return stats.normalize(motion.encode(canon, rig.facing, canonical=False))
