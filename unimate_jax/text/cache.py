"""On-disk cache of frozen text embeddings (prompts and joint names are encoded once).

Each entry is one `.npy` file named by sha1(encoder id + text): `<key>.npy` holds the pooled
vector (D,), `<key>.tokens.npy` the valid token states (L_i, D). The encoder id includes the
checkpoint's config hash and file size/mtime, so a changed checkpoint never reuses stale vectors.
Writes go to a temporary file in the same directory and are renamed into place (atomic on POSIX),
so concurrent workers or a killed job never leave a half-written entry; an unreadable entry is
treated as a miss and rewritten. An in-memory dict sits in front of the directory.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from unimate_jax.fileio import atomic_save_npy
from unimate_jax.text.errors import TextEncoderError


@dataclasses.dataclass
class CacheStats:
    memory_hits: int = 0
    disk_hits: int = 0
    misses: int = 0

    @property
    def hits(self) -> int:
        return self.memory_hits + self.disk_hits




def _check_list(texts) -> None:
    if isinstance(texts, str):
        raise TextEncoderError("expected a list of prompts, got a single str (wrap it in a list)")


class EmbeddingCache:
    """Pooled embeddings (and optionally token states) of `encoder`, memoised in `directory`.

    `encoder` is anything with `id`, `dim`, `embed(texts) -> (N, D)` and
    `encode(texts) -> ((N, L, D), (N, L))`: a `TextEncoder` (BERT / MiniLM or T5) or the data
    loader's `HashingTextEncoder`. The cache has the same two methods, so it stands in for its
    encoder wherever one is expected (the data loader, `animate`).
    """

    def __init__(self, directory: str | os.PathLike, encoder):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.encoder = encoder
        self.stats = CacheStats()
        self._memory: dict[str, np.ndarray] = {}

    def key(self, text: str, kind: str = "pooled") -> str:
        """File stem of `text`'s entry: sha1 over the encoder id, the entry kind and the text."""
        payload = f"{self.encoder.id}\0{kind}\0{text}".encode()
        return hashlib.sha1(payload).hexdigest()

    def _load(self, key: str, suffix: str, ndim: int) -> np.ndarray | None:
        path = self.directory / f"{key}{suffix}"
        if not path.is_file():
            return None
        try:
            value = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError):
            return None  # torn or foreign file: recompute and overwrite
        if value.ndim != ndim or value.shape[-1] != self.encoder.dim or value.dtype != np.float32:
            return None
        return value

    def _lookup(self, texts: Sequence[str], kind: str, suffix: str, ndim: int, compute):
        """Per-text arrays, computing the unique misses in one batched call."""
        texts = list(texts)
        keys = [self.key(t, kind) for t in texts]
        found: dict[str, np.ndarray] = {}
        missing: dict[str, str] = {}
        for text, key in zip(texts, keys):
            if key in missing:
                continue  # a duplicate of a miss in this call: computed once below
            if key in found or key in self._memory:
                found[key] = self._memory[key]
                self.stats.memory_hits += 1
                continue
            value = self._load(key, suffix, ndim)
            if value is not None:
                found[key] = self._memory[key] = value
                self.stats.disk_hits += 1
            else:
                missing[key] = text
        if missing:
            self.stats.misses += len(missing)
            for key, value in zip(missing, compute(list(missing.values()))):
                value = np.ascontiguousarray(value, dtype=np.float32)
                atomic_save_npy(self.directory / f"{key}{suffix}", value)
                found[key] = self._memory[key] = value
        return [found[k] for k in keys]

    def token_count(self, text: str) -> int:
        """Tokens of one text as its encoder counts them (not cached: no model call)."""
        return self.encoder.token_count(text)

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        """Pooled embeddings (N, D) float32 of `texts` (duplicates computed once)."""
        _check_list(texts)
        rows = self._lookup(texts, "pooled", ".npy", 1, lambda miss: list(self.encoder.embed(miss)))
        return np.stack(rows) if rows else np.zeros((0, self.encoder.dim), np.float32)

    def encode(self, texts: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Token states (N, L, D) float32 (zero-padded) and mask (N, L) bool of `texts`.

        L is the longest entry rounded up to a multiple of 16, as `TextEncoder.encode` pads.
        """
        def compute(miss):
            tokens, mask = self.encoder.encode(miss)
            return [tokens[i, : int(mask[i].sum())] for i in range(len(miss))]

        _check_list(texts)
        rows = self._lookup(texts, "tokens", ".tokens.npy", 2, compute)
        longest = max((r.shape[0] for r in rows), default=0)
        length = -(-longest // 16) * 16
        tokens = np.zeros((len(rows), length, self.encoder.dim), np.float32)
        mask = np.zeros((len(rows), length), bool)
        for i, r in enumerate(rows):
            tokens[i, : r.shape[0]] = r
            mask[i, : r.shape[0]] = True
        return tokens, mask
