"""`Plan`: the requests of one application call and what their clips must hold."""
from __future__ import annotations

import dataclasses

import numpy as np

from unimate_jax.applications.frames import held_errors


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """Requests for `Animator.generate` plus the poses their clips hold.

    Attributes:
      requests: the `animate.Request`s (known values, masks and frames filled in).
      reference: a source-frame `Animation` on the rig with the held poses at their frames
        (other frames are placeholders), shared by every request.
      mask: (T, J) bool, the held (frame, joint) entries.
    """

    requests: list
    reference: object
    mask: np.ndarray

    def errors(self, clips) -> list[dict]:
        """`frames.held_errors` of each generated clip against the held poses."""
        return [held_errors(c, self.reference, self.mask) for c in clips]

    def run(self, animator, steps=None, cfg=None) -> list:
        return animator.generate(self.requests, steps=steps, cfg=cfg)
