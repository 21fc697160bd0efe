"""A deterministic bag-of-words text source (no model, no weights) and the token-length fit
that every consumer of token states applies (`fit_text`)."""
from __future__ import annotations

import hashlib
import re
from typing import Sequence

import numpy as np

from unimate_jax.text.errors import TextEncoderError

_WORD = re.compile(r"[a-z0-9]+")


class HashingTextEncoder:
    """Deterministic bag-of-words text encoder (no model, no training): a cheap CPU stand-in.

    Each lowercase word maps to a fixed pseudo-random unit vector (seeded by blake2b of the word),
    token states are those vectors, the pooled embedding is their normalised mean. Similar
    captions share words and so get similar embeddings; that is enough for CPU-scale experiments
    and tests, not a substitute for FLAN-T5 / MiniLM in real training.
    """

    def __init__(self, dim: int = 32, max_tokens: int = 64):
        self.dim = int(dim)
        self.max_tokens = int(max_tokens)
        self.id = f"hashing-bow-{self.dim}"
        self._memo: dict[str, np.ndarray] = {}

    def _word(self, word: str) -> np.ndarray:
        v = self._memo.get(word)
        if v is None:
            seed = int.from_bytes(hashlib.blake2b(word.encode(), digest_size=8).digest(), "little")
            v = np.random.default_rng(seed).standard_normal(self.dim).astype(np.float32)
            v /= np.linalg.norm(v)
            self._memo[word] = v
        return v

    def tokens(self, text: str) -> list[str]:
        """The words of `text` that become token states (at most `max_tokens`)."""
        if not isinstance(text, str) or not text.strip():
            raise TextEncoderError(f"empty or non-string text {text!r}: expected a caption or joint name")
        return (_WORD.findall(text.lower()) or [text.strip().lower()])[: self.max_tokens]

    def token_count(self, text: str) -> int:
        return len(self.tokens(text))

    def encode(self, texts: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(N, L, D) float32 token states and (N, L) bool mask, L the longest text's words."""
        words = [self.tokens(t) for t in texts]
        length = max((len(w) for w in words), default=1)
        tokens = np.zeros((len(words), length, self.dim), np.float32)
        mask = np.zeros((len(words), length), bool)
        for i, ws in enumerate(words):
            tokens[i, : len(ws)] = [self._word(w) for w in ws]
            mask[i, : len(ws)] = True
        return tokens, mask

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        """(N, D) float32 unit vectors: the normalised mean of the token states."""
        tokens, mask = self.encode(texts)
        mean = tokens.sum(1) / np.maximum(mask.sum(1, keepdims=True), 1)
        return mean / np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-12)


def fit_text(tokens: np.ndarray, mask: np.ndarray, length: int):
    """Crop / zero-pad token states (N, L', D) and mask (N, L') to L = length."""
    n, have, d = tokens.shape
    out = np.zeros((n, length, d), np.float32)
    out_mask = np.zeros((n, length), bool)
    k = min(have, length)
    out[:, :k] = tokens[:, :k] * mask[:, :k, None]
    out_mask[:, :k] = mask[:, :k]
    return out, out_mask
