"""The arguments every application takes, checked one way: the rig, the prompts, the sample
count and the clip length (`keyframes`, `editing`, `expansion`, `windows` and `transfer` call
these, so a bad argument reads the same whichever application it was given to)."""
from __future__ import annotations

from unimate_jax.applications.frames import ApplicationError


def prepared_rig(animator, asset):
    """`asset` as the family's prepared rig: returned as it is when it already is one (it has a
    joint `bucket`), else `animator.prepare(asset)` (a path, an `io.RiggedAsset`, ...)."""
    return asset if hasattr(asset, "bucket") and hasattr(asset, "skeleton") else animator.prepare(asset)


def prompt_list(prompts) -> list[str]:
    """A prompt or a sequence of prompts as a non-empty list; ApplicationError when empty."""
    prompts = [prompts] if isinstance(prompts, str) else list(prompts)
    if not prompts:
        raise ApplicationError("no prompt given")
    return prompts


def check_samples(samples: int) -> int:
    """`samples` (clips per prompt), refused below 1."""
    if samples < 1:
        raise ApplicationError(f"samples must be >= 1, got {samples}")
    return samples


def clip_length(animator, frames, single_window: bool) -> int:
    """Frames of the clip: the model's window by default (`frames` None). Longer clips run in
    windows (`applications.windows`) unless `single_window` (then at most
    `Animator.check_frames`' limit); at least 2 frames either way."""
    t = animator.window if frames is None else int(frames)
    if single_window or t <= animator.window:
        return animator.check_frames(t)
    if t < 2:
        raise ApplicationError(f"frames must be >= 2, got {t}")
    return t
