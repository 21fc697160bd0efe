"""Reads an official UniMate `.pt` checkpoint with numpy alone: no torch, no pickled code run.

A torch checkpoint is a zip: `<prefix>/data.pkl` (a pickle of the saved object whose tensors
point at storages), `<prefix>/data/<key>` (each storage's raw bytes), `<prefix>/byteorder` and
`<prefix>/version`. The pickle is read by an unpickler whose `find_class` hands out only our own
stand-ins for the handful of globals a state dict needs (tensor rebuild functions, the typed
storage classes, `collections.OrderedDict`); any other global is refused, so no code from the
file runs. Tensors stay lazy references until a state dict we use asks for them: the released
checkpoints also carry the optimizer state (twice the weights) that conversion never reads.

The official trainer saves `model_state_dict` (the raw weights, every module path listed, so a
module shared by several blocks repeats its keys) and `ema_state_dict` (`shadow_params`: the
EMA copies as a list in `model.parameters()` order, where a shared parameter counts once);
inference copies the EMA list into the model when `training.use_ema` is set.
"""
from __future__ import annotations

import collections
import dataclasses
import io
import pickle
import zipfile
from pathlib import Path

import numpy as np

from unimate_jax.errors import UnimateError


class CheckpointError(UnimateError):
    """An official checkpoint that cannot be read (corrupt, truncated, foreign, unsafe)."""


# torch's typed storage classes -> the numpy dtype of their elements (bfloat16 is read as raw
# 16-bit words and widened to float32 below).
_STORAGE_DTYPES = {
    "FloatStorage": np.dtype("<f4"), "DoubleStorage": np.dtype("<f8"),
    "HalfStorage": np.dtype("<f2"), "BFloat16Storage": np.dtype("<u2"),
    "LongStorage": np.dtype("<i8"), "IntStorage": np.dtype("<i4"),
    "ShortStorage": np.dtype("<i2"), "CharStorage": np.dtype("i1"),
    "ByteStorage": np.dtype("u1"), "BoolStorage": np.dtype("?"),
}


@dataclasses.dataclass(frozen=True)
class _StorageType:
    name: str

    @property
    def dtype(self) -> np.dtype:
        return _STORAGE_DTYPES[self.name]


@dataclasses.dataclass(frozen=True)
class StorageRef:
    """One storage record of the archive: `data/<key>`, `numel` elements of `storage.dtype`."""

    storage: _StorageType
    key: str
    numel: int


@dataclasses.dataclass(frozen=True)
class TensorRef:
    """A tensor not yet read: a strided view (in elements) of one storage."""

    storage: StorageRef
    offset: int
    shape: tuple
    stride: tuple

    @property
    def identity(self) -> tuple:
        """Two state-dict entries with the same identity are one shared parameter."""
        return (self.storage.key, self.offset, self.shape, self.stride)


def _rebuild_tensor(storage, storage_offset, size, stride, requires_grad=False,
                    backward_hooks=None, metadata=None):
    if not isinstance(storage, StorageRef):
        raise CheckpointError("a tensor record does not point at a storage")
    try:
        shape = tuple(int(s) for s in size)
        strides = tuple(int(s) for s in stride)
        offset = int(storage_offset)
    except (TypeError, ValueError):
        raise CheckpointError("a tensor record has a malformed size or stride") from None
    if len(shape) != len(strides):
        raise CheckpointError(f"a tensor record has size {shape} but stride {strides}")
    return TensorRef(storage, offset, shape, strides)


def _rebuild_parameter(data, requires_grad=False, backward_hooks=None, *state):
    if not isinstance(data, TensorRef):
        raise CheckpointError("a parameter record does not hold a tensor")
    return data


def _ordered_dict(*args):
    # The pickle calls OrderedDict() with no arguments and fills it by SETITEMS.
    if args:
        raise CheckpointError("an OrderedDict record carries constructor arguments")
    return collections.OrderedDict()


_ALLOWED = {
    ("collections", "OrderedDict"): _ordered_dict,
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
    ("torch._utils", "_rebuild_tensor"): _rebuild_tensor,
    ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
}
_ALLOWED.update({("torch", name): _StorageType(name) for name in _STORAGE_DTYPES})


class _RestrictedUnpickler(pickle.Unpickler):
    """Unpickles a checkpoint's `data.pkl` into dicts, lists, scalars and `TensorRef`s."""

    def find_class(self, module, name):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise CheckpointError(
                f"refusing to load the pickled global {module}.{name} (an official checkpoint "
                "holds only tensors, storages and dicts)") from None

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise CheckpointError(f"unknown persistent record {str(pid)[:60]!r}")
        _, storage_type, key, _location, numel = pid
        if not isinstance(storage_type, _StorageType):
            raise CheckpointError("a storage record names no known storage type")
        return StorageRef(storage_type, str(key), int(numel))


class Checkpoint:
    """An opened official checkpoint: `.obj` is the saved object with `TensorRef` leaves.

    `array(ref)` reads one tensor as a numpy array (float32 for bfloat16 storages)."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.is_file():
            raise CheckpointError(f"checkpoint not found: {self.path}")
        try:
            self._zip = zipfile.ZipFile(self.path)
            names = self._zip.namelist()
        except (zipfile.BadZipFile, OSError, EOFError) as e:
            raise CheckpointError(f"{self.path}: not a readable torch zip checkpoint "
                                  f"(truncated or legacy format: {e})") from None
        pickles = [n for n in names if n.endswith("/data.pkl") and n.count("/") == 1]
        if len(pickles) != 1:
            raise CheckpointError(f"{self.path}: not a torch checkpoint (no single data.pkl record)")
        self._prefix = pickles[0][: -len("data.pkl")]
        self._names = set(names)
        order = self._read_record("byteorder", optional=True)
        if order is not None and order.strip() != b"little":
            raise CheckpointError(f"{self.path}: byte order {order!r} is not supported")
        try:
            data = self._zip.read(pickles[0])
            self.obj = _RestrictedUnpickler(io.BytesIO(data)).load()
        except CheckpointError as e:
            raise CheckpointError(f"{self.path}: {e}") from None
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError,
                IndexError, KeyError, zipfile.BadZipFile, OSError) as e:
            raise CheckpointError(f"{self.path}: corrupt checkpoint record data.pkl "
                                  f"({type(e).__name__}: {e})") from None
        self._storages: dict[str, np.ndarray] = {}

    def _read_record(self, name, optional=False):
        full = self._prefix + name
        if full not in self._names:
            if optional:
                return None
            raise CheckpointError(f"{self.path}: record {name} is missing (truncated checkpoint?)")
        try:
            return self._zip.read(full)
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
            raise CheckpointError(f"{self.path}: record {name} cannot be read "
                                  f"(truncated checkpoint? {e})") from None

    def _storage(self, ref: StorageRef) -> np.ndarray:
        if ref.key not in self._storages:
            raw = self._read_record(f"data/{ref.key}")
            dtype = ref.storage.dtype
            if len(raw) != ref.numel * dtype.itemsize:
                raise CheckpointError(f"{self.path}: storage {ref.key} has {len(raw)} bytes, its "
                                      f"record says {ref.numel} x {dtype.itemsize}")
            self._storages[ref.key] = np.frombuffer(raw, dtype)
        return self._storages[ref.key]

    def array(self, ref: TensorRef) -> np.ndarray:
        """The tensor `ref` as a contiguous numpy array (bfloat16 widened to float32)."""
        flat = self._storage(ref.storage)
        if any(s < 0 for s in ref.shape) or any(s < 0 for s in ref.stride) or ref.offset < 0:
            raise CheckpointError(f"{self.path}: tensor with negative size/stride/offset")
        last = ref.offset + sum((n - 1) * s for n, s in zip(ref.shape, ref.stride)) \
            if all(ref.shape) else ref.offset - 1
        if last >= flat.size:
            raise CheckpointError(f"{self.path}: a tensor of shape {ref.shape} runs past the end "
                                  f"of storage {ref.storage.key}")
        item = flat.dtype.itemsize
        out = np.lib.stride_tricks.as_strided(
            flat[ref.offset:], shape=ref.shape, strides=tuple(s * item for s in ref.stride),
            writeable=False) if all(ref.shape) else np.zeros(ref.shape, flat.dtype)
        out = np.array(out)  # contiguous copy, detached from the archive buffer
        if ref.storage.storage.name == "BFloat16Storage":
            out = (out.astype(np.uint32) << 16).view(np.float32)
        return out


@dataclasses.dataclass(frozen=True)
class StateDict:
    """The selected weights: official name -> array, in state-dict order (shared keys repeat)."""

    tensors: "collections.OrderedDict[str, np.ndarray]"
    weights: str          # "ema" or "raw"
    step: int | None      # the trainer's step record, when saved


def _state_dict_refs(obj, path) -> "collections.OrderedDict[str, TensorRef]":
    sd = obj.get("model_state_dict", obj) if isinstance(obj, dict) else None
    if not isinstance(sd, dict) or not sd:
        raise CheckpointError(f"{path}: no model_state_dict in the checkpoint")
    out = collections.OrderedDict()
    for name, ref in sd.items():
        if not isinstance(name, str) or not isinstance(ref, TensorRef):
            raise CheckpointError(f"{path}: model_state_dict entry {str(name)[:60]!r} is not a tensor")
        out[name] = ref
    return out


def _ema_names(refs, shadow, path) -> list[list[str]]:
    """For each EMA shadow entry, the state-dict names it fills.

    `parameters()` lists a parameter once, at its first module path; the state dict lists it at
    every path, all pointing at one storage view. Grouping names by that view, in first-seen
    order, gives the `parameters()` order (the official models register no persistent
    buffers, so every state-dict tensor is a parameter)."""
    groups: dict[tuple, list[str]] = {}
    for name, ref in refs.items():
        groups.setdefault(ref.identity, []).append(name)
    ordered = list(groups.values())
    if len(shadow) != len(ordered):
        raise CheckpointError(
            f"{path}: ema_state_dict has {len(shadow)} shadow parameters, the model state dict "
            f"{len(ordered)} distinct parameters")
    for i, (names, ref) in enumerate(zip(ordered, shadow)):
        if not isinstance(ref, TensorRef):
            raise CheckpointError(f"{path}: ema shadow parameter {i} is not a tensor")
        if ref.shape != refs[names[0]].shape:
            raise CheckpointError(f"{path}: ema shadow parameter {i} has shape {ref.shape}, "
                                  f"{names[0]} has {refs[names[0]].shape}")
    return ordered


def read_state_dict(path, *, raw_weights: bool = False, use_ema: bool = True) -> StateDict:
    """The weights an official checkpoint runs with, as numpy arrays by official name.

    EMA weights when the checkpoint has `ema_state_dict` and `use_ema` (the official config's
    `training.use_ema`), as official inference does; the raw `model_state_dict` with
    `raw_weights=True` or when there is no EMA."""
    ckpt = Checkpoint(path)
    obj = ckpt.obj
    refs = _state_dict_refs(obj, ckpt.path)
    step = obj.get("step") if isinstance(obj, dict) else None
    step = int(step) if isinstance(step, int) and not isinstance(step, bool) else None
    ema = obj.get("ema_state_dict") if isinstance(obj, dict) else None
    tensors = collections.OrderedDict()
    if not raw_weights and use_ema and ema is not None:
        shadow = ema.get("shadow_params") if isinstance(ema, dict) else None
        if not isinstance(shadow, list):
            raise CheckpointError(f"{ckpt.path}: ema_state_dict has no shadow_params list")
        filled = {}
        for names, ref in zip(_ema_names(refs, shadow, ckpt.path), shadow):
            value = ckpt.array(ref).astype(np.float32)
            for name in names:
                filled[name] = value
        for name in refs:
            tensors[name] = filled[name]
        return StateDict(tensors, "ema", step)
    cache: dict[tuple, np.ndarray] = {}
    for name, ref in refs.items():
        if ref.identity not in cache:
            cache[ref.identity] = ckpt.array(ref)
        tensors[name] = cache[ref.identity]
    return StateDict(tensors, "raw", step)
