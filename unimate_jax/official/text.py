"""The released models' text encoder: FLAN-T5-base from a local Hugging Face folder.

    text = FlanT5.load(directory, width=768)
    text.embed(texts)         -> (N, D) float32, the masked mean of the last hidden state
    text.embed_tokens(texts)  -> (tokens (N, L, D) float32, mask (N, L) bool), the token rows

The folder is what `hf download google/flan-t5-base` writes (`config.json`, `model.safetensors`,
`tokenizer.json`); only the encoder's tensors are read (`unimate_jax.text.t5`, no torch). The
released families were trained on 768-wide FLAN-T5-base states, so a folder of another width is
refused before anything is embedded. The folder is taken from `--text-encoder` or, when that is
not given, from the environment variable `UNIMATE_TEXT_ENCODER`.
"""
from __future__ import annotations

import json
import os
import pathlib
from typing import Sequence

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.text.encoder import TextEncoder
from unimate_jax.text.errors import TextEncoderError

ENV = "UNIMATE_TEXT_ENCODER"
HUB_ID = "google/flan-t5-base"


class OfficialTextError(UnimateError, ValueError):
    """No text-encoder folder, or one the converted model cannot use (type, width, files)."""


def resolve(directory: str | os.PathLike | None) -> pathlib.Path:
    """The text-encoder folder: `directory`, else `$UNIMATE_TEXT_ENCODER`; checked to exist
    and to hold a T5 `config.json` (cheap checks only: nothing is loaded)."""
    text = directory if directory else os.environ.get(ENV, "")
    if not text:
        raise OfficialTextError(
            f"a converted model needs the FLAN-T5-base text encoder: pass --text-encoder DIR "
            f"(a local folder of `hf download {HUB_ID}`) or set {ENV}")
    path = pathlib.Path(text).expanduser()
    where = "--text-encoder" if directory else ENV
    if not path.is_dir():
        raise OfficialTextError(f"{where} {path}: no such folder")
    config = path / "config.json"
    try:
        cfg = json.loads(config.read_text())
    except FileNotFoundError:
        raise OfficialTextError(f"{where} {path}: missing config.json (not a Hugging Face model "
                                "folder)") from None
    except (OSError, ValueError) as e:
        raise OfficialTextError(f"{config}: unreadable ({e})") from None
    if cfg.get("model_type") not in ("t5", "mt5"):
        raise OfficialTextError(f"{where} {path}: model_type {cfg.get('model_type')!r}, the "
                                f"released models use {HUB_ID} (model_type 't5')")
    return path


def check_width(directory: pathlib.Path, width: int) -> None:
    """Refuses a folder whose d_model is not the model's text width (from config.json)."""
    cfg = json.loads((directory / "config.json").read_text())
    d = cfg.get("d_model")
    if d != width:
        raise OfficialTextError(f"text encoder {directory} is {d} wide; the converted model takes "
                                f"{width}-wide embeddings ({HUB_ID})")


class FlanT5:
    """FLAN-T5 encoder states for `official.condition` (`embed`, `embed_tokens`)."""

    def __init__(self, encoder):
        self.encoder = encoder

    @classmethod
    def load(cls, directory: str | os.PathLike | None, width: int | None = None) -> "FlanT5":
        """From a folder (or `$UNIMATE_TEXT_ENCODER`), refusing one not `width` wide."""
        path = resolve(directory)
        if width is not None:
            check_width(path, int(width))

        try:
            encoder = TextEncoder.from_pretrained(path)
        except TextEncoderError as e:
            raise OfficialTextError(str(e)) from None
        if encoder.pooling != "mean" or encoder.normalize:
            raise OfficialTextError(f"{path}: a sentence-transformers head; the released models "
                                    "take the plain masked mean of the T5 encoder")
        return cls(encoder)

    @property
    def dim(self) -> int:
        return self.encoder.dim

    @property
    def id(self) -> str:
        return self.encoder.id

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        """(N, D) float32: the masked mean of the last hidden state (the official pooling)."""
        texts = list(texts)
        if not texts:
            return np.zeros((0, self.dim), np.float32)
        return self.encoder.embed(texts)

    def embed_tokens(self, texts: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(tokens (N, L, D) float32, zero at padding; mask (N, L) bool)."""
        return self.encoder.encode(list(texts))
