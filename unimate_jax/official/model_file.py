"""A converted released checkpoint as one `.npz`: loads with numpy alone (no torch, no pickle).

Layout:
  `state_dict/<official name>`  float32 arrays, the selected weights (EMA by default) under the
                                official state-dict names, every key the family's inventory has;
  `stats/<dataset type>/<key>`  float64 (12,) vectors: the official normalisation statistics
                                (`mean_root`, `std_root`, `mean_local`, `std_local`);
  `meta`                        uint8 bytes of a JSON object: format, family, the official
                                `config.json`, weights ("ema"/"raw"), step, source and the
                                fingerprint (inventory, config and weight hashes).
The weights stay in the official layout so the file does not depend on our param tree:
`official.params.from_state_dict` builds the Flax params when the file is loaded.
"""
from __future__ import annotations

import hashlib
import json
import os
import pathlib
import tempfile
from collections import OrderedDict

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.fileio import json_hash

FORMAT = "unimate-official-model/1"
FORMAT_PREFIX = "unimate-official-model/"


class OfficialModelFileError(UnimateError):
    """A converted model file that cannot be loaded (missing, foreign, damaged, other version)."""


def inventory_hash(tensors) -> str:
    """Hash of the (name, shape) list in order: which tensors a file holds."""
    return json_hash([[k, list(np.shape(v))] for k, v in tensors.items()])


def weights_hash(tensors) -> str:
    """sha256 over the float32 bytes of every tensor, in order (catches a damaged file)."""
    h = hashlib.sha256()
    for k, v in tensors.items():
        h.update(k.encode())
        h.update(np.ascontiguousarray(v, np.float32).tobytes())
    return h.hexdigest()[:16]


def save(path, tensors: "OrderedDict[str, np.ndarray]", stats: dict, official_config: dict, *,
         family: str, weights: str, step: int | None, source: str) -> pathlib.Path:
    """Writes the model file atomically (a temp file beside `path`, then a rename)."""
    path = pathlib.Path(path)
    tensors = OrderedDict((k, np.ascontiguousarray(v, np.float32)) for k, v in tensors.items())
    meta = {"format": FORMAT, "family": family, "official_config": official_config,
            "weights": weights, "step": step, "source": str(source),
            "order": list(tensors),
            "fingerprint": {"inventory_hash": inventory_hash(tensors),
                            "config_hash": json_hash(official_config),
                            "weights_hash": weights_hash(tensors)}}
    arrays = {f"state_dict/{k}": v for k, v in tensors.items()}
    for dtype_name, entry in stats.items():
        for key, value in entry.items():
            arrays[f"stats/{dtype_name}/{key}"] = np.asarray(value, np.float64)
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)   # uncompressed: float weights barely compress, and load is faster
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_meta(path) -> dict:
    """The `meta` record of an npz model file, or raises OfficialModelFileError."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise OfficialModelFileError(f"model file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(bytes(z["meta"]).decode())
    except (OSError, ValueError, KeyError, UnicodeDecodeError, EOFError) as e:
        raise OfficialModelFileError(f"{path} is not a model file ({type(e).__name__}: {e})") from None


def is_official(path) -> bool:
    """Whether `path` is a converted released checkpoint (of any format version)."""
    try:
        meta = read_meta(path)
    except OfficialModelFileError:
        return False
    return isinstance(meta.get("format"), str) and meta["format"].startswith(FORMAT_PREFIX)


def read(path) -> tuple[dict, "OrderedDict[str, np.ndarray]", dict]:
    """(meta, state-dict tensors, stats) of a converted file, format and hashes checked."""
    path = pathlib.Path(path)
    meta = read_meta(path)
    if meta.get("format") != FORMAT:
        raise OfficialModelFileError(
            f"{path}: model file format {meta.get('format')!r}, this version reads {FORMAT} "
            "(convert the experiment folder again with `unimate convert`)")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            tensors = OrderedDict((k, z[f"state_dict/{k}"]) for k in meta["order"])
            stats: dict = {}
            for name in sorted(n for n in names if n.startswith("stats/")):
                _, dtype_name, key = name.split("/", 2)
                stats.setdefault(dtype_name, {})[key] = z[name]
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise OfficialModelFileError(f"{path}: damaged model file ({type(e).__name__}: {e})") from None
    fp = meta.get("fingerprint") or {}
    if fp.get("inventory_hash") != inventory_hash(tensors):
        raise OfficialModelFileError(f"{path}: its tensors do not match its inventory (damaged file)")
    if fp.get("weights_hash") != weights_hash(tensors):
        raise OfficialModelFileError(f"{path}: weight hash mismatch (damaged file)")
    return meta, tensors, stats


def load(path):
    """A converted released checkpoint -> `official.OfficialModel` (our params, stats, family)."""
    from unimate_jax.official.family import OfficialModel, model_config
    from unimate_jax.official.params import from_state_dict

    meta, tensors, stats = read(path)
    config = model_config(meta["official_config"])
    if config.family != meta.get("family"):
        raise OfficialModelFileError(f"{path}: family {meta.get('family')!r} but its config is "
                                     f"{config.family!r}")
    params = from_state_dict(tensors, config.model)
    return OfficialModel(config=config, params=params, stats=stats, family=config.family)
