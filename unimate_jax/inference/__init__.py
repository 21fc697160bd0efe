"""Inference: the model file, the `Animator` (rig + prompt -> clips), clip decoding and batch
sampling from a pairs file. Never imports `unimate_jax.train` (a training workdir is opened by
`train.export.from_workdir`).

Names are handed on lazily: `inference.batch`, `family.request` and `inference.bundled` are
numpy only, so the CLI can read and check its inputs before `animator` and `model_file` import JAX.
"""
from __future__ import annotations

import importlib

_LAZY = {
    "Animator": "unimate_jax.inference.animator",
    "PRECISIONS": "unimate_jax.family.paper",
    "clip_noise": "unimate_jax.family.paper",
    "AnimateError": "unimate_jax.family.request",
    "Request": "unimate_jax.family.request",
    "Rig": "unimate_jax.family.request",
    "decode_clip": "unimate_jax.family.decode",
    "ModelFile": "unimate_jax.inference.model_file",
    "ModelFileError": "unimate_jax.inference.model_file",
    "DEFAULT_MODEL": "unimate_jax.inference.bundled",
    "Pair": "unimate_jax.inference.batch",
    "SampleReport": "unimate_jax.inference.batch",
    "read_pairs": "unimate_jax.inference.batch",
    "sample_pairs": "unimate_jax.inference.batch",
}

__all__ = list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'unimate_jax.inference' has no attribute {name!r}")
