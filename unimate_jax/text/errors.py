"""The error of the text package."""
from __future__ import annotations

from unimate_jax.errors import UnimateError


class TextEncoderError(UnimateError, ValueError):
    """A text-encoder problem: missing/mismatched checkpoint tensor, unreachable model, bad prompt."""
