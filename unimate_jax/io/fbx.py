"""FBX input through the assimp command line (`assimp export IN.fbx OUT.glb`).

FBX is a closed format; rather than a partial reader, FBX files are converted to GLB by assimp
(Debian/Ubuntu package `assimp-utils`) and then read by `unimate_jax.io.gltf.load_gltf`.
assimp 5.2 reads binary and ASCII FBX (it cannot read back the binary FBX it writes itself, so
tests make ASCII FBX with `-ffbxa`). Blender's glTF exporter is the alternative when assimp is
not installed.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from unimate_jax.io.errors import FormatError

MISSING = ("FBX input needs the assimp command line (Debian/Ubuntu: apt-get install assimp-utils), "
           "or convert it to .glb in Blender")


class FBXError(FormatError):
    """An FBX file that could not be converted: the message names the file and assimp's error."""


def convert_fbx(path: str | os.PathLike, out_dir: str | os.PathLike, timeout: float = 300.0) -> Path:
    """Converts an FBX file to `out_dir/<stem>.glb` with assimp and returns that path.

    Raises:
      FBXError when assimp is not on PATH, the input is missing, or the conversion fails or
      runs past `timeout` seconds (the message carries assimp's last error line).
    """
    path, out_dir = Path(path), Path(out_dir)
    exe = shutil.which("assimp")
    if exe is None:
        raise FBXError(f"{path}: {MISSING}")
    if not path.is_file():
        raise FBXError(f"{path}: no such file")
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{path.stem}.glb"
    # -fglb2: glTF 2.0 binary (assimp's "glb" id is the glTF 1.0 exporter).
    cmd = [exe, "export", str(path), str(out), "-fglb2"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace",
                              timeout=timeout, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise FBXError(f"{path}: assimp did not finish converting it within {timeout:g} s") from None
    except OSError as e:
        raise FBXError(f"{path}: could not run assimp ({e})") from None
    if proc.returncode != 0 or not out.is_file() or out.stat().st_size == 0:
        raise FBXError(f"{path}: assimp could not convert it ({_last_error(proc)})")
    return out


def _last_error(proc: subprocess.CompletedProcess) -> str:
    """assimp's last stderr line; it prints "ERROR: ..." on stdout, so that is the fallback."""
    err = [ln.strip() for ln in (proc.stderr or "").splitlines() if ln.strip()]
    if err:
        return err[-1]
    out = [ln.strip() for ln in (proc.stdout or "").splitlines() if ln.strip()]
    flagged = [ln for ln in out if "error" in ln.lower()]
    if flagged or out:
        return (flagged or out)[-1]
    return f"exit status {proc.returncode}"
