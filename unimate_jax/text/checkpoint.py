"""The tensors of a Hugging Face checkpoint folder (`model.safetensors` or its shards), read by name."""
from __future__ import annotations

import json
import os
from typing import Iterator, Mapping, Sequence

import numpy as np
from safetensors import safe_open

from unimate_jax.text.errors import TextEncoderError


class Checkpoint:
    """The tensors of a Hugging Face checkpoint directory (`model.safetensors` or shards).

    Tensors are read lazily by name (a full FLAN-T5 checkpoint also holds the decoder, which we
    never read). `take` checks the shape against what the Flax module expects, so a wrong or
    truncated checkpoint fails with the tensor name, both shapes and the directory.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = os.fspath(directory)
        index = os.path.join(self.directory, "model.safetensors.index.json")
        single = os.path.join(self.directory, "model.safetensors")
        if os.path.isfile(single):
            self.files = [single]
            self._where = None
        elif os.path.isfile(index):
            try:
                with open(index) as f:
                    weight_map = json.load(f)["weight_map"]
            except (OSError, ValueError, KeyError) as e:
                raise TextEncoderError(f"{index}: unreadable safetensors index ({e})") from None
            self._where = {k: os.path.join(self.directory, v) for k, v in weight_map.items()}
            self.files = sorted(set(self._where.values()))
        else:
            raise TextEncoderError(
                f"{self.directory}: no model.safetensors (or model.safetensors.index.json); "
                "convert the checkpoint to safetensors first")
        self._names: dict[str, str] = {}
        for path in self.files:
            try:
                with safe_open(path, framework="np") as f:
                    for k in f.keys():
                        self._names[k] = path
            except Exception as e:  # safetensors raises its own SafetensorError / OSError
                raise TextEncoderError(f"{path}: unreadable safetensors file ({e})") from None

    def names(self) -> list[str]:
        return list(self._names)

    def __contains__(self, name: str) -> bool:
        return name in self._names

    def find(self, *candidates: str) -> str | None:
        """The first candidate name present in the checkpoint, or None."""
        return next((c for c in candidates if c in self._names), None)

    def take(self, name: str | Sequence[str], shape: tuple[int, ...]):
        """Tensor `name` (or the first present of several aliases) as float32 with `shape`."""
        aliases = (name,) if isinstance(name, str) else tuple(name)
        found = self.find(*aliases)
        if found is None:
            raise TextEncoderError(
                f"{self.directory}: missing tensor {aliases[0]!r} (expected shape {tuple(shape)})")
        try:
            with safe_open(self._names[found], framework="np") as f:
                value = f.get_tensor(found)
        except Exception as e:
            raise TextEncoderError(f"{self._names[found]}: cannot read tensor {found!r} ({e})") from None
        if tuple(value.shape) != tuple(shape):
            raise TextEncoderError(
                f"{self.directory}: tensor {found!r} has shape {tuple(value.shape)}, "
                f"expected {tuple(shape)}")
        return np.asarray(value, dtype=np.float32)

    def fingerprint(self) -> str:
        """Size and mtime of every tensor file: a changed checkpoint gives another fingerprint."""
        parts = []
        for path in self.files:
            st = os.stat(path)
            parts.append(f"{os.path.basename(path)}:{st.st_size}:{st.st_mtime_ns}")
        return ";".join(parts)


def flatten_tree(tree: Mapping, prefix: tuple = ()) -> Iterator[tuple[tuple, object]]:
    """(path, leaf) of every leaf of a nested mapping (a Flax param tree), depth first in the
    mapping's order; a path is the tuple of keys from the root."""
    for k, v in tree.items():
        if isinstance(v, Mapping):
            yield from flatten_tree(v, prefix + (k,))
        else:
            yield prefix + (k,), v


def unflatten_tree(flat: Mapping[tuple, object]) -> dict:
    """The nested dict of {path: leaf} (`flatten_tree`'s inverse)."""
    tree: dict = {}
    for path, v in flat.items():
        node = tree
        for k in path[:-1]:
            node = node.setdefault(k, {})
        node[path[-1]] = v
    return tree
