"""What a `--checkpoint` names, without importing JAX: the bundled model file (`DEFAULT_MODEL`,
also named `default`), the errors a damaged `.npz` raises, and the official (PyTorch) inputs
that `unimate convert` must turn into a model file first. A resumed `unimate evaluate` names the
model in its manifest before (and without) loading it, and the commands check --checkpoint
before JAX loads."""
from __future__ import annotations

import json
import os
import pathlib
import re
import shlex
import zipfile
import zlib

import numpy as np

DEFAULT_MODEL = pathlib.Path(__file__).resolve().parents[1] / "assets" / "default_model.npz"
DEFAULT_NAME = "default"   # `--checkpoint default`: the bundled model, as no --checkpoint

# What reading an `.npz` raises on a file that is none or is damaged: a cut-off archive
# (zipfile.BadZipFile, EOFError), a corrupt member (zlib.error, BadZipFile's CRC check), no zip
# at all (ValueError: numpy would then suggest pickle), a missing member (KeyError).
NPZ_ERRORS = (OSError, ValueError, EOFError, KeyError, UnicodeDecodeError,
              zipfile.BadZipFile, zlib.error)

_STEP_RE = re.compile(r"^checkpoint_step_(\d+)\.pt$")   # the official trainer's checkpoint names
_TORCH_SUFFIXES = (".pt", ".pth")


def is_default(checkpoint) -> bool:
    """Whether `checkpoint` names the bundled model (None or the word `default`)."""
    return checkpoint is None or (isinstance(checkpoint, str) and checkpoint == DEFAULT_NAME)


def _official_steps(folder: pathlib.Path) -> list[int]:
    ckpts = folder / "checkpoints"
    if not ckpts.is_dir():
        return []
    return sorted(int(m.group(1)) for p in ckpts.iterdir() if (m := _STEP_RE.match(p.name)))


def _convert_line(exp: pathlib.Path, step: int | None = None) -> tuple[str, str]:
    """(the `unimate convert` command line for experiment folder `exp`, the model file it writes)."""
    out = f"{exp.resolve().name}.npz"
    line = f"unimate convert {shlex.quote(str(exp))} --out {shlex.quote(out)}"
    return line + (f" --step {step}" if step is not None else ""), out


def convert_first(path) -> str | None:
    """The one-line error for an official UniMate checkpoint given where a model file is expected
    (its experiment folder, or a PyTorch `.pt` file), with the `unimate convert` command that
    makes the model file; None for anything else."""
    path = pathlib.Path(path).expanduser()
    if path.is_dir():
        if not (_official_steps(path) or (path / "dataset_stats.npy").is_file()):
            return None
        line, out = _convert_line(path)
        return (f"{path} is an official UniMate experiment folder (a released PyTorch checkpoint), "
                f"not a model file; convert it once with `{line}`, then pass --checkpoint {out}")
    if not (path.is_file() and path.suffix.lower() in _TORCH_SUFFIXES):
        return None
    exp = path.parent.parent
    m = _STEP_RE.match(path.name)
    if m and path.parent.name == "checkpoints" and (exp / "config.json").is_file():
        line, out = _convert_line(exp, int(m.group(1)))
        return (f"{path} is an official UniMate checkpoint (PyTorch), not a model file; convert "
                f"its experiment folder once with `{line}`, then pass --checkpoint {out}")
    return (f"{path} is a PyTorch checkpoint, not a model file; a released UniMate checkpoint is "
            "converted from its experiment folder (config.json, dataset_stats.npy, "
            "checkpoints/checkpoint_step_N.pt) with `unimate convert EXP_DIR --out MODEL.npz`, "
            "then pass --checkpoint MODEL.npz")


def unreadable(path, error: BaseException) -> str:
    """The one-line reason why `.npz` file `path` could not be read (`error`: one of
    `NPZ_ERRORS`): empty, not an npz archive at all, or damaged / truncated."""
    path = pathlib.Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(2)
    except OSError as e:
        return f"{path} cannot be read ({e.strerror or e})"
    if not head:
        return f"{path} is empty (a truncated download or copy?); a model file is an .npz archive"
    if head != b"PK":   # every zip (so every .npz) starts with "PK"
        return f"{path} is not a unimate model file (not an .npz archive)"
    # zipfile says "File is not a zip file" of a cut-off archive (its index is at the end).
    cut = isinstance(error, EOFError) or str(error) == "File is not a zip file"
    detail = "" if cut else f": {error}"
    return (f"{path} is damaged or truncated (an unreadable .npz archive{detail}); download, "
            "export or convert it again")


def model_family(checkpoint) -> str:
    """The family of --checkpoint's model, from the file's own metadata (read with numpy, before
    JAX): "released" for a converted released model, else "paper" (the bundled model, a model
    file, a training workdir, a `ModelFile`)."""
    if not isinstance(checkpoint, (str, os.PathLike)):
        return "paper"
    path = pathlib.Path(checkpoint).expanduser()
    if not path.is_file() or path.suffix.lower() != ".npz":
        return "paper"
    try:
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                return "paper"
            meta = json.loads(bytes(z["meta"]).decode())
    except NPZ_ERRORS:   # not ours to judge: the model loader names a damaged or foreign file
        return "paper"
    fmt = str(meta.get("format", "")) if isinstance(meta, dict) else ""
    return "released" if fmt.startswith("unimate-official-model/") else "paper"
