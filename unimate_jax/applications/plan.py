"""`Plan`: the requests of one application call and what their clips must hold."""
from __future__ import annotations

import dataclasses

import numpy as np

from unimate_jax.applications.frames import held_errors


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """Requests for `Animator.generate` plus the poses their clips hold.

    Attributes:
      requests: the `animate.Request`s (known values, masks and frames filled in); for a
        windowed plan, those of its first window.
      reference: a source-frame `Animation` on the rig with the held poses at their frames
        (other frames are placeholders), shared by every request; `frames` long.
      mask: (frames, J) bool, the held (frame, joint) entries of the whole clip.
      starts: first frame of each window (`windows.window_starts`); (0,): one sampler window.
      blend: generated frames after each window's overlap eased onto the held motion.
      source: the `Animation` the held values come from (windowed plans; None: nothing held
        but the overlaps), and source_index: (frames,) int, the source frame held at each clip
        frame (-1: none), so later windows re-express the held values in their own frame.
    """

    requests: list
    reference: object
    mask: np.ndarray
    starts: tuple = (0,)
    blend: int = 0
    source: object = None
    source_index: np.ndarray | None = None

    @property
    def frames(self) -> int:
        return int(self.mask.shape[0])

    @property
    def window(self) -> int:
        return int(self.requests[0].frames)

    @property
    def joins(self) -> list[int]:
        """Frame (in the long clip) of the first generated frame after each window's overlap."""
        return [a + self.window for a in self.starts[:-1]]

    def errors(self, clips) -> list[dict]:
        """`frames.held_errors` of each generated clip against the held poses."""
        return [held_errors(c, self.reference, self.mask) for c in clips]

    def run(self, animator, steps=None, cfg=None) -> list:
        if len(self.starts) > 1:
            from unimate_jax.applications.windows import run_windows

            return run_windows(animator, self, steps=steps, cfg=cfg)
        return animator.generate(self.requests, steps=steps, cfg=cfg)
