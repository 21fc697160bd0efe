"""Errors of a training run (every family's): the CLI prints them as one line."""
from __future__ import annotations

from unimate_jax.errors import UnimateError


class TrainingError(UnimateError):
    """Training stopped on a condition the user has to look at (non-finite loss, ...)."""


class NonFiniteError(TrainingError):
    """The loss or the gradients became NaN/inf; the last good checkpoint is kept."""
