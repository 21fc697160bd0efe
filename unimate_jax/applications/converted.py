"""Clips longer than the released models' 60-frame window, and motion expansion (paper Sec. 5.5),
with a converted model.

A clip of N frames is generated in windows of 60 starting at s_0 = 0 < s_1 < ... (the chain of
`--chain`: s_i = i (60 - K); `--frames N`: `applications.windows.window_starts`). Window i > 0
holds its overlap with the clip so far, frames s_i .. (end of the clip so far), with the official
replacement-style Euler (held requests of `official.released`), in its own canonical frame: the
held features are the clip's from s_i, realigned as the official loader realigns a crop
(`representation.realign`: the facing at the window's first frame becomes the identity). The
generated window is turned back into the clip's frame (`unrealign`, the exact inverse) and its
frames after the overlap are appended in feature space. The features hold facing-relative
positions and velocities, so the root path, integrated from the velocities over the whole
clip when it is decoded once (`to_animation`), continues through every seam.

Then, as for the bundled model (`applications.expansion`): the first `blend` generated frames
after each seam are eased onto the held motion (`blend_join`), raised back to the clip's floor
where the blend pushed them below it, and with the animator's `foot_lock` the whole clip is
foot locked. Window i, sample k starts from the noise of (seed + i, k).
"""
from __future__ import annotations

import numpy as np

from unimate_jax import kinematics
from unimate_jax import rotations as rot
from unimate_jax.applications.expansion import blend_join, default_overlap
from unimate_jax.applications.windows import default_blend, window_starts
from unimate_jax.official.released import ReleasedAnimateError
from unimate_jax.family.request import Request
from unimate_jax.official.representation import WINDOW, denormalise, realign, to_animation


def unrealign(clip: np.ndarray, parents, facing: np.ndarray) -> np.ndarray:
    """(T, J, 12) raw features realigned to face +Z at their first frame, turned back so that
    frame's facing is `facing` (3, 3): the inverse of `representation.realign` (facing slot
    F -> F r0, the root's children's rotation slots R -> r0^T R)."""
    clip = clip.copy()
    clip[:, 0, 3:9] = rot.matrix_to_rot6d(rot.rot6d_to_matrix(clip[:, 0, 3:9]) @ facing)
    for j in np.nonzero(np.asarray(parents)[1:] == 0)[0] + 1:
        clip[:, j, 3:9] = rot.matrix_to_rot6d(facing.T @ rot.rot6d_to_matrix(clip[:, j, 3:9]))
    return clip


def _normalised(rig, raw: np.ndarray, slots: int) -> np.ndarray:
    """(T, J, 12) raw -> (slots, 12, T) normalised (padding slots zero, as the loader pads)."""
    std = np.where(rig.std > 0, rig.std, 1.0)
    out = np.zeros((slots, 12, raw.shape[0]), np.float32)
    out[:rig.num_joints] = ((raw - rig.mean) / std).transpose(1, 2, 0)
    return out


def long_features(animator, prepared, chains, starts, *, seed: int = 0, steps=None,
                  cfg=None) -> tuple[list, list]:
    """The windows of `long_clips`, in feature space (arguments there).

    Returns (clips, windows): per chain the (starts[-1] + 60, J, 12) raw features of the whole
    clip in its canonical frame, and per window and chain the window's (60, J, 12) raw features
    turned into that frame (its first `overlap` frames are the held ones)."""
    family = animator.family
    rig, slots = prepared.rig, family.slots
    starts = [int(s) for s in starts]
    if starts[0] != 0 or any(b - a < 1 or b - a >= WINDOW for a, b in zip(starts, starts[1:])):
        raise ReleasedAnimateError(f"window starts {starts}: each window must overlap the one "
                                   f"before by 1..{WINDOW - 1} frames")
    clips = [np.zeros((0, rig.num_joints, 12))] * len(chains)
    windows = []
    for i, a in enumerate(starts):
        k = clips[0].shape[0] - a                           # frames held from the clip so far
        if i == 0:
            reqs = [Request(prepared, prompts[i], seed + i, sample, WINDOW)
                    for prompts, sample in chains]
        else:
            mask = family.frame_mask(range(k))
            reqs = [Request(prepared, prompts[i], seed + i, sample, WINDOW, known=_normalised(
                rig, np.concatenate([realign(c[a:], rig.parents),
                                     np.zeros((WINDOW - k,) + c.shape[1:])]), slots),
                known_mask=mask) for (prompts, sample), c in zip(chains, clips)]
        x = animator.features(reqs, steps=steps, cfg=cfg)
        raws = [denormalise(rig, xi) for xi in x]          # (60, J, 12) in the window's frame
        if i:
            raws = [unrealign(r, rig.parents, rot.rot6d_to_matrix(c[a, 0, 3:9]))
                    for r, c in zip(raws, clips)]
        windows.append(raws)
        clips = [np.concatenate([c, r[k:]]) for c, r in zip(clips, raws)]
    return clips, windows


def long_clips(animator, prepared, chains, starts, names, *, blend: int, seed: int = 0,
               steps=None, cfg=None, frames: int | None = None) -> list:
    """`Animation`s of `starts[-1] + 60` frames (cut to `frames`), one per chain.

    chains: (prompts, sample) per clip, one prompt per window (len(starts)); all clips run
    each window in one sampler call. names: one per clip. blend: generated frames eased after
    each seam."""
    animator.reset()
    clips, _ = long_features(animator, prepared, chains, starts, seed=seed, steps=steps, cfg=cfg)
    seams = [a + WINDOW for a in starts[:-1]]
    out = []
    for c, name in zip(clips, names):
        c = c[:frames] if frames else c
        clip = to_animation(prepared.rig, _normalised(prepared.rig, c, animator.slots), name=name)
        for b in seams:
            if b < clip.num_frames:
                clip = _unsink(blend_join(clip, b, min(blend, clip.num_frames - b)), b, blend)
        if animator.foot_lock:
            clip, report = animator.family.lock(prepared, clip)
            animator.last_foot_lock.append(report)
            animator.timings["foot_lock"] = animator.timings.get("foot_lock", 0.0) + report.seconds
        out.append(clip)
    return out


def _unsink(clip, seam: int, blend: int):
    """The blended frames [seam, seam + blend) raised to the floor of the frames before the
    seam where the blend pushed them below it (the asset's frame is y up; only the root moves)."""
    if blend <= 0:
        return clip
    low = kinematics.world_positions(clip)[..., 1].min(axis=1)
    lift = np.zeros(clip.num_frames)
    span = slice(seam, min(seam + blend, clip.num_frames))
    lift[span] = np.maximum(low[:seam].min() - low[span], 0.0)
    if not lift.any():
        return clip
    return clip.replace(root_positions=clip.root_positions + lift[:, None] * [0.0, 1.0, 0.0])


def check_overlap(overlap, blend) -> tuple[int, int]:
    """(overlap, blend) with the bundled defaults (10 and 10 of 60), or one error."""
    k = default_overlap(WINDOW) if overlap is None else int(overlap)
    if not 1 <= k < WINDOW:
        raise ReleasedAnimateError(f"overlap must be in [1, {WINDOW - 1}] for the released "
                                   f"models' {WINDOW}-frame windows, got {k}")
    m = default_blend(WINDOW, k) if blend is None else int(blend)
    if not 0 <= m <= WINDOW - k:
        raise ReleasedAnimateError(f"blend must be in [0, {WINDOW - k}] (the frames after the "
                                   f"overlap), got {m}")
    return k, m


def chain_starts(segments: int, overlap: int) -> list[int]:
    """First frame of each `--chain` segment: 60 - overlap frames after the one before."""
    return [i * (WINDOW - int(overlap)) for i in range(segments)]


def chain(animator, prepared, prompts, *, overlap=None, blend=None, seed: int = 0,
          samples: int = 1, steps=None, cfg=None) -> list:
    """Motion expansion: one clip per sample of 60 + (n - 1)(60 - overlap) frames, window i
    under prompt i, named "prompt 1 -> prompt 2 -> ..."."""
    prompts = [prompts] if isinstance(prompts, str) else list(prompts)
    if not prompts:
        raise ReleasedAnimateError("no prompt given: a chain needs at least one prompt")
    k, m = check_overlap(overlap, blend)
    starts = chain_starts(len(prompts), k)
    name = " -> ".join(p.strip() for p in prompts)[:64]
    return long_clips(animator, prepared, [(prompts, s) for s in range(samples)], starts,
                      [name] * samples, blend=m, seed=seed, steps=steps, cfg=cfg)


def animate_long(animator, prepared, prompts, frames: int, *, overlap=None, blend=None,
                 seed: int = 0, samples: int = 1, steps=None, cfg=None) -> list:
    """`frames` (> 60) frames per prompt and sample (prompt-major), every window under the same
    prompt, the window starts spread evenly (`window_starts`)."""
    prompts = [prompts] if isinstance(prompts, str) else list(prompts)
    k, m = check_overlap(overlap, blend)
    starts = window_starts(frames, WINDOW, k)
    chains = [([p] * len(starts), s) for p in prompts for s in range(samples)]
    return long_clips(animator, prepared, chains, starts, [p for p in prompts for _ in range(samples)],
                      blend=m, seed=seed, steps=steps, cfg=cfg, frames=frames)
