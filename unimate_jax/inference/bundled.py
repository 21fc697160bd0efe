"""Where the bundled model file lives, without importing JAX: a resumed `unimate evaluate` names
the model in its manifest before (and without) loading it."""
from __future__ import annotations

import pathlib

DEFAULT_MODEL = pathlib.Path(__file__).resolve().parents[1] / "assets" / "default_model.npz"
