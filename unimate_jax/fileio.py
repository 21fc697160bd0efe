"""Crash-safe file writes and canonical JSON: the one place each of these is done.

Writes go to a temp file beside the target, fsync, then `os.replace`: a reader never sees a
half-written file, and an interrupted write leaves the previous version (and no temp file)
behind. `json_hash` is the canonical-JSON hash behind every fingerprint and cache key
(checkpoints, the zoo cache, curation configs, text-encoder ids).
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def _read_umask() -> int:
    """The process umask, read once at import.

    `os.umask` can only be read by setting it; doing that on every write would, for a moment,
    give files created by other threads (the loader's) mode 0666. Linux reports it in
    /proc/self/status without changing it; elsewhere it is set and restored once, here.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def atomic_write_bytes(path, data: bytes) -> None:
    """Writes `data` to `path` atomically (parent folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp creates 0600; results are ordinary files
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    """Writes UTF-8 text with '\\n' line ends to `path` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, obj, *, indent: int | None = 1) -> None:
    """Writes `obj` as JSON atomically: sorted keys (reruns give identical bytes), UTF-8, a
    trailing newline."""
    atomic_write_text(path, json.dumps(obj, indent=indent, sort_keys=True, ensure_ascii=False) + "\n")


def atomic_save_npy(path, array) -> None:
    """Saves one numpy array as .npy atomically."""
    buf = io.BytesIO()
    np.save(buf, array)
    atomic_write_bytes(path, buf.getvalue())


def canonical_json(obj, *, default=str) -> bytes:
    """`obj` as JSON with sorted keys and default separators (what every hash here is over).

    `default` turns values JSON lacks into JSON (str: numpy scalars, paths -> their text).
    """
    return json.dumps(obj, sort_keys=True, default=default).encode()


def json_hash(obj, length: int = 16, *, algorithm: str = "sha256", default=str) -> str:
    """Hex digest prefix of `canonical_json(obj)`: the project's fingerprints and cache keys.

    The arguments keep each existing key stable (changing them renames caches / checkpoints):
    checkpoints and curation use sha256[:16], the zoo cache sha256[:12], text-encoder ids
    sha1[:16].
    """
    return hashlib.new(algorithm, canonical_json(obj, default=default)).hexdigest()[:length]
