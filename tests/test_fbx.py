"""FBX input via the assimp command line: error paths (always) and a real conversion (with assimp)."""
from __future__ import annotations

import os
import shutil
import stat

import numpy as np
import pytest

from unimate_jax import io as uio
from unimate_jax.errors import UnimateError
from unimate_jax.io import FBXError, FormatError, RiggedAsset, convert_fbx, save_gltf
from unimate_jax.io.fbx import MISSING

HAVE_ASSIMP = shutil.which("assimp") is not None


def _fake_assimp(folder, script, monkeypatch):
    """Puts an executable `assimp` shell script first on PATH (it shadows a real assimp)."""
    folder.mkdir(exist_ok=True)
    exe = folder / "assimp"
    exe.write_text("#!/bin/sh\n" + script)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", f"{folder}{os.pathsep}{os.environ.get('PATH', '')}")


def _one_line(err):
    msg = str(err.value)
    assert isinstance(err.value, FormatError) and isinstance(err.value, UnimateError)
    assert "\n" not in msg
    return msg


def test_missing_assimp(tmp_path, monkeypatch):
    fbx = tmp_path / "rig.fbx"
    fbx.write_bytes(b"Kaydara FBX Binary  \0")
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(FBXError) as err:
        convert_fbx(fbx, tmp_path / "out")
    assert _one_line(err) == f"{fbx}: {MISSING}"
    assert "apt-get install assimp-utils" in MISSING and "Blender" in MISSING
    with pytest.raises(FBXError, match="needs the assimp command line"):
        uio.load(fbx)


def test_missing_assimp_via_which(tmp_path, monkeypatch):
    monkeypatch.setattr("unimate_jax.io.fbx.shutil.which", lambda name: None)
    with pytest.raises(FBXError, match="needs the assimp command line"):
        uio.load(tmp_path / "RIG.FBX")  # suffix case does not matter


@pytest.mark.parametrize("stream", ["stdout", "stderr"])
def test_failed_conversion_reports_assimps_last_error(stream, tmp_path, monkeypatch):
    redirect = " 1>&2" if stream == "stderr" else ""
    _fake_assimp(tmp_path / "bin", "echo 'Launching asset import ... OK'\n"
                 f"echo 'ERROR: Failed to load file: FBX-Tokenize bad block'{redirect}\nexit 10\n",
                 monkeypatch)
    fbx = tmp_path / "broken.fbx"
    fbx.write_bytes(b"garbage")
    with pytest.raises(FBXError) as err:
        uio.load(fbx)
    assert _one_line(err) == (f"{fbx}: assimp could not convert it "
                              "(ERROR: Failed to load file: FBX-Tokenize bad block)")


def test_conversion_timeout_and_missing_input(tmp_path, monkeypatch):
    _fake_assimp(tmp_path / "bin", "exec sleep 5\n", monkeypatch)  # exec: the kill reaches sleep
    fbx = tmp_path / "slow.fbx"
    fbx.write_bytes(b"x")
    with pytest.raises(FBXError, match=r"did not finish converting it within 0\.2 s"):
        convert_fbx(fbx, tmp_path / "out", timeout=0.2)
    with pytest.raises(FBXError, match="no such file"):
        convert_fbx(tmp_path / "gone.fbx", tmp_path / "out")


def _small_rig(tmp_path):
    """A 3-joint skinned strip written by save_gltf (a GLB that assimp can turn into FBX)."""
    from unimate_jax.skeleton import Skeleton

    skel, _ = Skeleton.from_parents([-1, 0, 1], [[0, 1, 0], [0, 1, 0], [0, 1, 0]],
                                    ["root", "mid", "tip"])
    y = np.repeat(np.arange(4.0), 2) * 0.75 + 1.0
    verts = np.stack([np.tile([-0.2, 0.2], 4), y, np.zeros(8)], 1)
    faces = np.array([[0, 1, 3], [0, 3, 2], [2, 3, 5], [2, 5, 4], [4, 5, 7], [4, 7, 6]])
    joints = np.zeros((8, 4), np.int64)
    joints[:, 0] = np.minimum(np.arange(8) // 3, 2)
    weights = np.tile([1.0, 0, 0, 0], (8, 1))
    asset = RiggedAsset(skel, verts, faces, joints, weights, name="strip")
    save_gltf(tmp_path / "strip.glb", asset)
    return asset, tmp_path / "strip.glb"


@pytest.mark.skipif(not HAVE_ASSIMP, reason="assimp command line not installed (assimp-utils)")
def test_real_fbx_conversion(tmp_path):
    import subprocess

    asset, glb = _small_rig(tmp_path)
    fbx = tmp_path / "strip.fbx"
    # ASCII FBX: assimp 5.2 cannot read back the binary FBX it writes itself.
    subprocess.run(["assimp", "export", str(glb), str(fbx), "-ffbxa"], check=True,
                   capture_output=True, timeout=60)
    out = convert_fbx(fbx, tmp_path / "conv")
    assert out == tmp_path / "conv" / "strip.glb" and out.read_bytes()[:4] == b"glTF"
    loaded = uio.load(fbx)
    assert loaded.name == "strip"
    assert {"root", "mid", "tip"} <= set(loaded.skeleton.names)
    assert loaded.num_vertices == asset.num_vertices and loaded.faces.shape == asset.faces.shape
    # Same bind pose (assimp may add a scene root above the skeleton, with identity transform).
    rest = {n: p for n, p in zip(loaded.skeleton.names, loaded.skeleton.rest_positions)}
    np.testing.assert_allclose([rest[n] for n in ("root", "mid", "tip")],
                               asset.skeleton.rest_positions, atol=1e-4)
    np.testing.assert_allclose(np.sort(loaded.vertices, axis=0), np.sort(asset.vertices, axis=0), atol=1e-5)
    assert list((tmp_path / "conv").iterdir()) == [out]


@pytest.mark.skipif(not HAVE_ASSIMP, reason="assimp command line not installed (assimp-utils)")
def test_fbx_source_is_handed_back_as_glb(tmp_path):
    import subprocess

    from unimate_jax import kinematics
    from unimate_jax.animation import Animation
    from unimate_jax.io import load_gltf

    _, glb = _small_rig(tmp_path)
    fbx = tmp_path / "strip.fbx"
    subprocess.run(["assimp", "export", str(glb), str(fbx), "-ffbxa"], check=True,
                   capture_output=True, timeout=60)
    asset, source = uio.load_source(fbx)
    assert source.suffix == ".glb" and source.is_file()
    skel = asset.skeleton
    q = np.tile([np.cos(0.3), 0.0, 0.0, np.sin(0.3)], (4, skel.num_joints, 1))
    clip = Animation(skel, q, np.tile(skel.offsets[0], (4, 1)), fps=30.0)
    uio.save_like(tmp_path / "out.glb", clip, asset, source, name="bend")
    back = load_gltf(tmp_path / "out.glb")
    new = [a for a in back.animations if a.name == "bend"]
    assert len(new) == 1 and back.num_vertices == asset.num_vertices
    pos, ref = kinematics.world_positions(new[0]), kinematics.world_positions(clip)
    assert np.abs(pos - ref).max() < 1e-5 * max(np.abs(ref).max(), 1.0)
