"""The slot cut: integrate only the joint slots up to the batch's largest rig.

A denoiser that masks padded joint slots out of every attention and pooling gives valid joints
outputs that do not depend on the padding (1.7e-6 relative at most on every released family's
fixture, float32 rounding), so a fixed-step solver may leave those slots out. Every distinct
slot count compiles the sampler again, so counts round up to a multiple.
"""
from __future__ import annotations

import jax


def default_slot_multiple() -> int:
    """The rounding of the integrated slots, a trade of compiles against padded work: on CPU a
    large clip takes minutes and its compile seconds, so the count is exact (1); on an
    accelerator a clip takes seconds, so counts share multiples of 8."""
    return 1 if jax.default_backend() == "cpu" else 8


def slot_count(joints: int, slots: int, multiple: int | None | str = "auto") -> int:
    """Slots to integrate for a batch whose largest rig has `joints` joints: rounded up to
    `multiple` ("auto": `default_slot_multiple()`; None or 0: every slot), at most `slots`."""
    if multiple == "auto":
        multiple = default_slot_multiple()
    if not multiple:
        return int(slots)
    return int(min(slots, -(-int(joints) // int(multiple)) * int(multiple)))
