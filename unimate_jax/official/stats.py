"""Reads an official `dataset_stats.npy` without running pickled code.

The official trainer saves its normalisation statistics with `np.save(path, dict)`: a 0-d
object array whose pickle holds `{dataset_type: {"mean_root", "std_root", "mean_local",
"std_local"}}`, each a float vector over the 12 feature channels (root: joint 0; local: every
other joint). The pickle is read by an unpickler that knows only numpy's array and dtype
reconstructors (as our own stand-ins) and this layout; anything else is refused.
"""
from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np
from numpy.lib import format as npy_format

from unimate_jax.errors import UnimateError

DATASET_TYPES = ("truebones", "mixamo", "objaverse")
STAT_KEYS = ("mean_root", "std_root", "mean_local", "std_local")


class StatsError(UnimateError):
    """A `dataset_stats.npy` that is missing, corrupt or not in the official layout."""


class _DType:
    """Stand-in for `numpy.dtype(spec, align, copy)` plus its pickled byte-order state."""

    def __init__(self, spec, align=False, copy=True):
        if spec not in ("f8", "f4", "O8"):
            raise StatsError(f"array dtype {spec!r} is not a float vector")
        self.spec, self.order = spec, "<"

    def __setstate__(self, state):
        if not isinstance(state, tuple) or len(state) < 2 or state[1] not in ("<", ">", "|", "="):
            raise StatsError("malformed dtype record")
        self.order = "<" if state[1] in ("|", "=") else state[1]


class _Array:
    """Stand-in for `numpy.core.multiarray._reconstruct(ndarray, (0,), b'b')`."""

    def __init__(self, cls, shape, typecode):
        if cls is not _NDARRAY:
            raise StatsError("an array record reconstructs something other than an ndarray")
        self.value = None

    def __setstate__(self, state):
        if not isinstance(state, tuple) or len(state) != 5:
            raise StatsError("malformed array record")
        _version, shape, dtype, fortran, data = state
        if not isinstance(dtype, _DType) or not isinstance(shape, tuple):
            raise StatsError("malformed array record")
        if dtype.spec == "O8":
            if shape != () or not isinstance(data, list) or len(data) != 1:
                raise StatsError("an object array other than the top-level dict")
            self.value = data[0]
            return
        if not isinstance(data, bytes):
            raise StatsError("a float array record without raw data")
        dt = np.dtype(dtype.order + dtype.spec)
        count = int(np.prod(shape)) if shape else 1
        if len(data) != count * dt.itemsize:
            raise StatsError("an array record's data does not match its shape")
        self.value = np.frombuffer(data, dt).reshape(shape, order="F" if fortran else "C") \
            .astype(np.float64)


_NDARRAY = object()
_ALLOWED = {
    ("numpy._core.multiarray", "_reconstruct"): _Array,
    ("numpy.core.multiarray", "_reconstruct"): _Array,
    ("numpy", "ndarray"): _NDARRAY,
    ("numpy", "dtype"): _DType,
}


class _StatsUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise StatsError(f"refusing to load the pickled global {module}.{name}") from None

    def persistent_load(self, pid):
        raise StatsError("unexpected persistent record")


def _value(x):
    return x.value if isinstance(x, _Array) else x


def load_stats(path) -> dict[str, dict[str, np.ndarray]]:
    """`{dataset_type: {mean_root, std_root, mean_local, std_local}}`, float64 arrays of shape
    (12,), for every dataset type the file holds (a subset of truebones / mixamo / objaverse)."""
    path = Path(path)
    if not path.is_file():
        raise StatsError(f"dataset stats not found: {path}")
    try:
        raw = path.read_bytes()
        f = io.BytesIO(raw)
        version = npy_format.read_magic(f)
        read_header = (npy_format.read_array_header_1_0 if version == (1, 0)
                       else npy_format.read_array_header_2_0)
        shape, _fortran, dtype = read_header(f)
        if shape != () or dtype != np.dtype("O"):
            raise StatsError(f"{path}: not a pickled dict (array {dtype} of shape {shape})")
        top = _value(_StatsUnpickler(f).load())
    except StatsError as e:
        raise StatsError(e.args[0] if str(e).startswith(str(path)) else f"{path}: {e}") from None
    except (ValueError, EOFError, pickle.UnpicklingError, TypeError, AttributeError,
            IndexError, KeyError, OSError) as e:
        raise StatsError(f"{path}: corrupt dataset stats ({type(e).__name__}: {e})") from None
    if not isinstance(top, dict) or not top:
        raise StatsError(f"{path}: dataset stats are not a dict of dataset types")
    out = {}
    for dtype_name, entry in top.items():
        if dtype_name not in DATASET_TYPES:
            raise StatsError(f"{path}: unknown dataset type {dtype_name!r} "
                             f"(known: {', '.join(DATASET_TYPES)})")
        if not isinstance(entry, dict):
            raise StatsError(f"{path}: stats of {dtype_name!r} are not a dict")
        unknown = sorted(set(entry) - set(STAT_KEYS), key=str)
        missing = [k for k in STAT_KEYS if k not in entry]
        if unknown or missing:
            raise StatsError(f"{path}: stats of {dtype_name!r}: "
                             + (f"unknown keys {unknown}" if unknown else f"missing {missing}"))
        arrays = {}
        for key in STAT_KEYS:
            value = _value(entry[key])
            if not isinstance(value, np.ndarray) or value.shape != (12,):
                raise StatsError(f"{path}: {dtype_name}.{key} is not a 12-channel vector")
            if not np.all(np.isfinite(value)) or (key.startswith("std") and np.any(value <= 0)):
                raise StatsError(f"{path}: {dtype_name}.{key} has non-finite or non-positive values")
            arrays[key] = value
        out[dtype_name] = arrays
    return out
