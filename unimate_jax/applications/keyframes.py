"""Keyframes and in-betweening (paper Sec. 5.5): poses at chosen frames held, the rest generated.

Pose sources: frames of a motion of the same rig (a BVH or GLB clip) or the rig's rest pose.
`keyframes` keeps the source's timing: source frame a is held at frame a of the clip (or at
`to[i]`), and the clip's canonical frame is the one of the source frame that plays at the clip's
frame 0, so the held poses are, in the model's frame, exactly where a training clip would have
them. `inbetween` makes the clip run from the first to the last given frame: source frames
(a_0, ..., a_n) are held at (0, ..., a_n - a_0) of an (a_n - a_0 + 1)-frame clip. Either way the
held poses land where they were in the asset's frame (`applications.frames`). A clip longer than
the model's window runs in overlapping windows (`applications.windows`); the clip is grounded on
the floor of the source motion (`Request.ground`).
"""
from __future__ import annotations

import re
from typing import Sequence

import numpy as np

from unimate_jax.animation import Animation
from unimate_jax.applications.frames import (ApplicationError, clip_frame, known_features,
                                             load_motion, match_rig, rest_clip)
from unimate_jax.applications.inputs import check_samples, clip_length, prepared_rig, prompt_list
from unimate_jax.applications.plan import Plan
from unimate_jax.applications.windows import windowed_plan
from unimate_jax.family.request import Request

REST = "rest"
_RANGE = re.compile(r"^(\d+):(\d+)$")


def parse_frames(text: str) -> tuple[int, ...]:
    """'0,30,59' -> (0, 30, 59); 'a:b' is the frames a .. b-1 ('0:10,59')."""
    out = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        m = _RANGE.match(item)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b <= a:
                raise ApplicationError(f"frame range {item!r} is empty (write a:b with b > a)")
            out += range(a, b)
        elif item.isdigit():
            out.append(int(item))
        else:
            raise ApplicationError(f"bad frame index {item!r} in {text!r}: expected numbers "
                                   "like 0,30,59 or ranges like 0:10")
    if not out:
        raise ApplicationError(f"no frame indices in {text!r}")
    return tuple(sorted(set(out)))


def _frames_list(at, what: str) -> list[int]:
    at = parse_frames(at) if isinstance(at, str) else tuple(int(a) for a in at)
    if not at:
        raise ApplicationError(f"no {what} given")
    if len(set(at)) != len(at):
        raise ApplicationError(f"repeated {what} in {list(at)}")
    return list(at)


def keyframe_plan(animator, rig, prompts, source, at, *, to: Sequence[int] | None = None,
                  frames: int | None = None, seed: int = 0, samples: int = 1, clip=None,
                  single_window: bool = False, overlap=None, blend=None) -> Plan:
    """The requests of `keyframes` (see there) and the poses their clips hold."""
    rig = prepared_rig(animator, rig)
    prompts = prompt_list(prompts)
    check_samples(samples)
    t = clip_length(animator, frames, single_window)
    at = _frames_list(at, "keyframe indices")
    to = list(at) if to is None else _frames_list(to, "target frames")
    if len(to) != len(at):
        raise ApplicationError(f"{len(at)} keyframes but {len(to)} target frames")
    bad = [b for b in to if not 0 <= b < t]
    if bad:
        raise ApplicationError(f"keyframe {bad[0]} is outside the {t}-frame clip (frames 0..{t - 1}); "
                               "give more frames or other indices")
    if source is None or (isinstance(source, str) and source == REST):
        src, transform, ground = rest_clip(rig, max(at) + 1), animator.family.rest_frame(rig), None
    else:
        src = match_rig(rig, load_motion(source, clip, "keyframes"), "keyframe source")
        bad = [a for a in at if not 0 <= a < src.num_frames]
        if bad:
            raise ApplicationError(f"keyframe {bad[0]} is outside the source motion's "
                                   f"{src.num_frames} frames (0..{src.num_frames - 1} at 30 fps)")
        anchor = min(max(at[0] - to[0], 0), src.num_frames - 1)  # the source frame at clip frame 0
        transform = clip_frame(animator, rig, src, anchor)
        ground = animator.family.ground_level(rig, src)  # held poses stand where the source clip stands
    feats = known_features(animator, rig, src, transform)
    j = rig.num_joints
    known = np.zeros((t, j, 12))
    mask = np.zeros((t, j), bool)
    index = np.full(t, -1)
    ref_rot = np.zeros((t, j, 4))
    ref_rot[..., 0] = 1.0
    ref_root = np.repeat(rig.skeleton.offsets[:1], t, 0)
    for a, b in zip(at, to):
        known[b], mask[b], index[b] = feats[a], True, a
        ref_rot[b], ref_root[b] = src.rotations[a], src.root_positions[a]
    reference = Animation(rig.skeleton, ref_rot, ref_root, 30.0, None, "keyframes")
    if t > animator.window and not single_window:
        return windowed_plan(animator, rig, prompts, t,
                             first=lambda w: (known[:w], mask[:w], transform), reference=reference,
                             mask=mask, source=src, source_index=index, overlap=overlap,
                             blend=blend, seed=seed, samples=samples, ground=ground)
    reqs = [Request(rig, p, seed, k, t, known, mask, transform, ground)
            for p in prompts for k in range(samples)]
    return Plan(reqs, reference, mask)


def keyframes(animator, asset, prompts, source, at, *, to=None, frames=None, seed: int = 0,
              samples: int = 1, steps=None, cfg=None, clip=None,
              single_window: bool = False) -> list[Animation]:
    """Clips under `prompts` that hold the poses of `source` at the frames `at`.

    Args:
      animator: an `inference.Animator`.
      asset: the rig (path, `io.RiggedAsset`, `Skeleton` or a prepared `Rig`).
      prompts: a prompt or a list of prompts.
      source: a motion of the same rig (path, `io.RiggedAsset`, `Animation`; joints matched by
        name) or "rest" / None for the rig's rest pose.
      at: source frame indices (30 fps), a sequence or a string like "0,30,59" or "0:10,59".
      to: where each is held in the clip (default: the same indices).
      frames: clip length (default the model's); every `to` must be inside it. Longer than the
        model's window: overlapping windows of it (`applications.windows`), unless
        `single_window` (one window, at most 4x the model's).
      seed, samples, steps, cfg: as `Animator.animate` (prompt-major order).
      clip: the animation of a multi-animation source (name or index; default the last).
    Returns:
      `Animation`s in the asset's frame whose held frames equal the source poses there.
    """
    plan = keyframe_plan(animator, asset, prompts, source, at, to=to, frames=frames, seed=seed,
                         samples=samples, clip=clip, single_window=single_window)
    return plan.run(animator, steps, cfg)


def inbetween_plan(animator, rig, prompts, source, at, *, seed: int = 0, samples: int = 1,
                   clip=None, single_window: bool = False, overlap=None, blend=None) -> Plan:
    """The requests of `inbetween`: source frames `at` held at `at - at[0]` of a clip of
    `at[-1] - at[0] + 1` frames (in windows when that is longer than the model's)."""
    at = sorted(_frames_list(at, "keyframe indices"))
    if len(at) < 2:
        raise ApplicationError(f"in-betweening needs a start and an end frame, got {at}")
    to = [a - at[0] for a in at]
    return keyframe_plan(animator, rig, prompts, source, at, to=to, frames=to[-1] + 1, seed=seed,
                         samples=samples, clip=clip, single_window=single_window,
                         overlap=overlap, blend=blend)


def inbetween(animator, asset, prompts, source, at, *, seed: int = 0, samples: int = 1,
              steps=None, cfg=None, clip=None, single_window: bool = False) -> list[Animation]:
    """A transition under `prompts` from source frame `at[0]` to `at[-1]` (and through any
    frames between), `at[-1] - at[0] + 1` frames long (in windows when longer than the model's);
    arguments as `keyframes`."""
    plan = inbetween_plan(animator, asset, prompts, source, at, seed=seed, samples=samples, clip=clip,
                          single_window=single_window)
    return plan.run(animator, steps, cfg)
