"""Text-guided motion editing (paper Sec. 5.5): chosen joints resampled under a new prompt,
every other joint keeps the source motion exactly.

The edited clip is the source window (frames `start` .. `start + frames - 1` at 30 fps) in its
own canonical frame (anchored at the window's first frame); every (frame, joint) outside the
selection is held, so the kept joints' local rotations (and the root path, unless the root is
selected) are the source's, and every kept joint whose ancestors are all kept stays exactly
where it was in the asset's frame. Joints come from `unimate_jax.joint_groups`: group names
(`upper_body`, `left_arm`, `tail`, ...) and raw joint names. A window longer than the model's
runs in overlapping windows (`applications.windows`); the clip is grounded on the floor of the
source motion (`Request.ground`), not on the asset's rest pose or own clip.
"""
from __future__ import annotations

import numpy as np

from unimate_jax import joint_groups
from unimate_jax.animation import Animation
from unimate_jax.applications.frames import (ApplicationError, clip_frame, frame_range,
                                             known_features, load_motion, match_rig)
from unimate_jax.applications.inputs import check_samples, clip_length, prepared_rig, prompt_list
from unimate_jax.applications.plan import Plan
from unimate_jax.applications.windows import windowed_plan
from unimate_jax.family.request import Request


def selected_joints(rig, joints) -> tuple[int, ...]:
    """BFS indices chosen by `joints`: a spec string or names for `joint_groups.resolve_joints`,
    a sequence of int indices, or a (J,) bool mask."""
    j = rig.num_joints
    arr = None if isinstance(joints, str) else np.asarray(joints)
    if arr is not None and arr.dtype == bool:
        if arr.shape != (j,):
            raise ApplicationError(f"joint mask of shape {arr.shape}, the rig has {j} joints")
        return tuple(int(i) for i in np.flatnonzero(arr))
    if arr is not None and arr.size and np.issubdtype(arr.dtype, np.integer):
        bad = [int(i) for i in arr.ravel() if not 0 <= i < j]
        if bad:
            raise ApplicationError(f"joint index {bad[0]} outside the rig's 0..{j - 1}")
        return tuple(sorted(set(int(i) for i in arr.ravel())))
    return joint_groups.resolve_joints(rig.skeleton, joints, rig.standard_names)


def edit_plan(animator, rig, motion, joints, prompts, *, start: int = 0, frames: int | None = None,
              seed: int = 0, samples: int = 1, clip=None, single_window: bool = False,
              overlap=None, blend=None) -> Plan:
    """The requests of `edit` (see there) and the poses their clips hold."""
    rig = prepared_rig(animator, rig)
    prompts = prompt_list(prompts)
    check_samples(samples)
    src = match_rig(rig, load_motion(motion, clip, "motion to edit"), "motion to edit")
    if not 0 <= start < src.num_frames:
        raise ApplicationError(f"start frame {start} is outside the motion's {src.num_frames} "
                               f"frames (0..{src.num_frames - 1} at 30 fps)")
    t = src.num_frames - start if frames is None else int(frames)
    if start + t > src.num_frames:
        raise ApplicationError(f"frames {start}..{start + t - 1} run past the motion's "
                               f"{src.num_frames} frames")
    t = clip_length(animator, t, single_window)
    window = src.replace(rotations=src.rotations[start:start + t],
                         root_positions=src.root_positions[start:start + t])
    chosen = selected_joints(rig, joints)
    if not chosen:
        raise ApplicationError("no joints selected to edit")
    mask = np.ones((t, rig.num_joints), bool)
    mask[:, list(chosen)] = False
    transform = clip_frame(animator, rig, window, 0)
    ground = animator.family.ground_level(rig, src)  # the edited clip stands where the --motion clip stands
    if t > animator.window and not single_window:
        w = animator.window
        # Velocities of the first window's last frame from the source's next frame.
        known0 = known_features(animator, rig, frame_range(src, start, start + w + 1), transform)[:w]
        return windowed_plan(animator, rig, prompts, t,
                             first=lambda w: (known0, mask[:w], transform), reference=window,
                             mask=mask, source=src, source_index=start + np.arange(t),
                             overlap=overlap, blend=blend, seed=seed, samples=samples,
                             ground=ground)
    known = known_features(animator, rig, window, transform)
    reqs = [Request(rig, p, seed, k, t, known, mask, transform, ground)
            for p in prompts for k in range(samples)]
    return Plan(reqs, window, mask)


def edit(animator, asset, motion, joints, prompts, *, start: int = 0, frames=None, seed: int = 0,
         samples: int = 1, steps=None, cfg=None, clip=None, single_window: bool = False) -> list[Animation]:
    """The source motion with `joints` resampled under `prompts`.

    Args:
      animator: an `inference.Animator`.
      asset: the rig (path, `io.RiggedAsset`, `Skeleton` or a prepared `Rig`).
      motion: a motion of the same rig (path, `io.RiggedAsset` or `Animation`).
      joints: what to resample: "upper_body", "left_arm,tail", "mixamorig:LeftArm+", a list of
        names or indices, or a (J,) bool mask (`joint_groups`).
      prompts: a prompt or a list of prompts (one clip per prompt and sample).
      start, frames: the window of the motion to edit (30 fps frames; default all of it). Longer
        than the model's window: overlapping windows of it (`applications.windows`), unless
        `single_window` (one window, at most 4x the model's).
      seed, samples, steps, cfg: as `Animator.animate`.
      clip: the animation of a multi-animation file (name or index; default the last).
    Returns:
      `Animation`s in the asset's frame, `frames` long, grounded on the floor of `motion`.
    """
    plan = edit_plan(animator, asset, motion, joints, prompts, start=start, frames=frames, seed=seed,
                     samples=samples, clip=clip, single_window=single_window)
    return plan.run(animator, steps, cfg)
