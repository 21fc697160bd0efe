"""Where the package keeps what it computes once: text embeddings, the procedural zoo's shards,
XLA executables (the compilation cache is switched on by the CLI only, `cli.common`)."""
from __future__ import annotations

import os
import pathlib


def cache_root(config=None) -> pathlib.Path:
    """`config.data.cache_dir`, else `$UNIMATE_CACHE`, else `~/.cache/unimate`."""
    root = (config.data.get("cache_dir") if config is not None else None) \
        or os.environ.get("UNIMATE_CACHE") or "~/.cache/unimate"
    return pathlib.Path(root).expanduser()
