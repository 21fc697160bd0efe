"""The single-file model: EMA params + feature statistics + config + fingerprint in one `.npz`.

This is what ships inside the package (`unimate_jax/assets/default_model.npz`) and what
`unimate export` writes from an Orbax training workdir (`train.export.from_workdir` reads one).
It loads with numpy alone (no Orbax, no pickle: `np.load(allow_pickle=False)`), so a
pip-installed package animates with no download.

Layout of the npz:
  `params/<a>/<b>/...`  float32 arrays, one per leaf of the Flax param tree (EMA weights);
  `meta`                uint8 bytes of a JSON object: format, config (the full ConfigDict),
                        stats (`motion.FeatureStats.to_dict()`), fingerprint (`model.fingerprint.fingerprint`:
                        the param-tree hash and the shape-config hash), step, source.
"""
from __future__ import annotations

import dataclasses
import io as _io
import json
import pathlib
from typing import Any

import jax
import ml_collections
import numpy as np

from unimate_jax.config_loading import fix_tuples
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_bytes
from unimate_jax.inference.bundled import (DEFAULT_MODEL, NPZ_ERRORS, convert_first, is_default,
                                          unreadable)
from unimate_jax.model.fingerprint import fingerprint as make_fingerprint
from unimate_jax.model.tadit import TADiT, param_shapes
from unimate_jax.motion import FeatureStats

FORMAT = "unimate-model/1"


class ModelFileError(UnimateError):
    """A model file or workdir that cannot be loaded (missing, foreign, corrupt, incomplete)."""


@dataclasses.dataclass(frozen=True)
class ModelFile:
    """A loaded model: nested dict of float32 numpy params, stats, config and metadata."""

    params: dict
    stats: Any                   # motion.FeatureStats
    config: Any                  # ml_collections.ConfigDict (model, flow, sampling, data, ...)
    fingerprint: dict
    step: int
    source: str                  # where it came from (file path or workdir)

    @property
    def param_count(self) -> int:
        return int(sum(np.size(x) for x in _leaves(self.params)))


def _leaves(tree):
    for v in tree.values():
        if isinstance(v, dict):
            yield from _leaves(v)
        else:
            yield v


def _flatten(tree: dict, prefix: str = "params") -> dict[str, np.ndarray]:
    out = {}
    for k, v in tree.items():
        if "/" in k:
            raise ModelFileError(f"param name {k!r} contains '/'")
        key = f"{prefix}/{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = np.asarray(v, np.float32)
    return out


def _unflatten(flat: dict[str, np.ndarray]) -> dict:
    tree: dict = {}
    for key, value in flat.items():
        node = tree
        *parents, leaf = key.split("/")[1:]
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return tree


def save(path, params, stats, config, fingerprint: dict, *, step: int, source: str) -> None:
    """Writes the model file atomically. `params` is any pytree of dicts (jax or numpy leaves)."""
    params = jax.tree.map(lambda x: np.asarray(x, np.float32), jax.device_get(params))
    meta = {"format": FORMAT, "config": json.loads(config.to_json_best_effort()),
            "stats": stats.to_dict(), "fingerprint": fingerprint, "step": int(step),
            "source": str(source)}
    arrays = _flatten(dict(params))
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)
    buf = _io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def read_npz(path) -> dict[str, np.ndarray]:
    """Every array of the `.npz` file `path`, read with numpy alone (no pickle); a file that is
    no npz archive, or a damaged or truncated one, is one `ModelFileError` naming it."""
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):   # a bare .npy array (no zip, so no "PK")
            raise ValueError("an .npy array, not an .npz archive")
        with z:
            return {k: z[k] for k in z.files}
    except NPZ_ERRORS as e:
        raise ModelFileError(unreadable(path, e)) from None


def _meta(flat: dict, path) -> dict:
    """The JSON object of the `meta` member, popped from `flat`."""
    if "meta" not in flat:
        raise ModelFileError(f"{path} is not a unimate model file (an .npz without a 'meta' record)")
    try:
        meta = json.loads(bytes(flat.pop("meta")).decode())
    except (ValueError, UnicodeDecodeError):
        raise ModelFileError(f"{path} is damaged: its 'meta' record is not JSON") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{path} is not a unimate model file (its 'meta' record is not an "
                             "object)")
    return meta


def load(path=None) -> ModelFile:
    """Reads a model file (default: the bundled one); checks format, stats and the fingerprint."""
    path = pathlib.Path(path) if path is not None else DEFAULT_MODEL
    official = convert_first(path)
    if official:
        raise ModelFileError(official)
    if not path.is_file():
        if path == DEFAULT_MODEL:
            raise ModelFileError(
                f"the bundled default model {path} is missing from this installation; reinstall "
                "unimate-jax from a source tree that has it, or pass --checkpoint DIR|FILE")
        raise ModelFileError(f"model file not found: {path}")
    flat = read_npz(path)
    meta = _meta(flat, path)
    if str(meta.get("format", "")).startswith("unimate-official-model/"):
        # A `unimate convert` output: released weights in the official layout, loaded by
        # `unimate_jax.official.load`; rigs, text and the commands come with part 2 (issue 22).
        raise ModelFileError(f"{path} is a converted released checkpoint (family "
                             f"{meta.get('family')}); the animate/sample commands cannot run it yet, "
                             "load it with unimate_jax.official.load")
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{path}: unknown model file format {meta.get('format')!r}, expected {FORMAT}")
    params = _unflatten(flat)
    config = ml_collections.ConfigDict(meta["config"])
    fix_tuples(config)
    fp = meta["fingerprint"]
    check_fingerprint(config, params, fp, str(path))
    stats = FeatureStats.from_dict(meta["stats"], source=f"{path} stats")
    return ModelFile(params, stats, config, fp, int(meta.get("step", 0)), str(path))


def check_fingerprint(config, params, fingerprint: dict, source: str) -> None:
    """The param tree must be the one the config builds (catches a foreign or edited file)."""
    abstract = param_shapes(TADiT(config.model))
    expected = make_fingerprint(config.model, abstract)
    found = make_fingerprint(config.model, jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype), params))
    if found["param_tree_hash"] != expected["param_tree_hash"]:
        raise ModelFileError(f"{source}: its parameters do not match its model config "
                             "(foreign or damaged model file)")
    if fingerprint.get("param_tree_hash") != expected["param_tree_hash"]:
        raise ModelFileError(f"{source}: fingerprint {fingerprint.get('param_tree_hash')} does not "
                             f"match the model it holds ({expected['param_tree_hash']})")


def resolve(checkpoint=None) -> ModelFile:
    """None or `"default"` -> the bundled model; a path -> a model file; a `ModelFile` is passed
    through. An official experiment folder or `.pt` is refused with its `unimate convert` line.

    A training workdir (a folder) is read by `unimate_jax.train.export.from_workdir`, which
    needs the trainer's checkpoint code; inference never imports it."""
    if is_default(checkpoint):
        return load()
    if isinstance(checkpoint, ModelFile):
        return checkpoint
    path = pathlib.Path(checkpoint).expanduser()
    official = convert_first(path)
    if official:
        raise ModelFileError(official)
    if path.is_dir():
        raise ModelFileError(f"{path} is a folder: a training workdir loads with "
                             "unimate_jax.train.export.from_workdir (or `unimate export` it to a "
                             "model file)")
    return load(path)
