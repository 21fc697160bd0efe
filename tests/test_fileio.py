"""fileio: atomic writes (no temp files left, ordinary modes), canonical JSON hashing."""
import hashlib
import json
import os
import stat
from pathlib import PurePosixPath

import pytest

from unimate_jax import fileio


def test_atomic_writes_never_touch_the_process_umask(tmp_path, monkeypatch):
    """Setting the umask to read it races with other threads creating files (the loader's):
    the writers use the value read once at import."""
    def forbidden(mask):
        raise AssertionError("os.umask called during a write")

    monkeypatch.setattr(os, "umask", forbidden)
    fileio.atomic_write_json(tmp_path / "a.json", {"b": 1, "a": [1, 2]})
    fileio.atomic_write_text(tmp_path / "t.txt", "x\n")
    mode = stat.S_IMODE((tmp_path / "a.json").stat().st_mode)
    assert mode == 0o666 & ~fileio._UMASK
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "t.txt"]  # no temp files


def test_umask_read_once_matches_the_process_umask():
    mask = os.umask(0o022)
    os.umask(mask)
    assert fileio._UMASK == mask


def test_atomic_write_json_is_sorted_utf8_with_a_newline(tmp_path):
    fileio.atomic_write_json(tmp_path / "c.json", {"b": "é", "a": 1})
    text = (tmp_path / "c.json").read_text(encoding="utf-8")
    assert text == '{\n "a": 1,\n "b": "é"\n}\n' and json.loads(text) == {"a": 1, "b": "é"}


def test_failed_json_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "d.json"
    fileio.atomic_write_json(path, {"ok": True})
    with pytest.raises(TypeError):
        fileio.atomic_write_json(path, {"bad": object()})
    assert json.loads(path.read_text()) == {"ok": True} and [p.name for p in tmp_path.iterdir()] == ["d.json"]


def test_json_hash_is_the_canonical_json_digest_every_key_was_made_with():
    """Fingerprints and cache keys on disk (checkpoints, zoo caches, curation manifests, text
    ids) were made with these exact digests: the helper must keep giving them."""
    obj = {"b": (1, 2), "a": {"y": 1.5, "x": "s"}}
    text = json.dumps(obj, sort_keys=True).encode()
    assert fileio.json_hash(obj) == hashlib.sha256(text).hexdigest()[:16]
    assert fileio.json_hash(obj, 12) == hashlib.sha256(text).hexdigest()[:12]
    assert fileio.json_hash(obj, 16, algorithm="sha1") == hashlib.sha1(text).hexdigest()[:16]
    assert fileio.json_hash({"p": PurePosixPath("x/y")}) == fileio.json_hash({"p": "x/y"})  # default=str
