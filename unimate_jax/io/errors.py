"""Errors raised by the file readers and writers (BVH, glTF/GLB)."""
from __future__ import annotations

from unimate_jax.errors import UnimateError


class FormatError(UnimateError, ValueError):
    """A file that cannot be read or written: the message names the file and the line or node."""


class BVHError(FormatError):
    """Malformed BVH: the message reads "<file>:<line>: <what is wrong>"."""


class GLTFError(FormatError):
    """Malformed or unsupported glTF/GLB: the message names the file and the node or accessor."""
