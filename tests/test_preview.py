"""render_preview / render_frames / save_contact_sheet on the demo quadruped walking.

Every mesh render uses the same asset and a 60-frame clip, so the jitted LBS compiles once.
"""
import shutil
import sys

import numpy as np
import pytest
from PIL import Image

from unimate_jax import preview
from unimate_jax.data import zoo
from unimate_jax.data.skinning import DEMO_SEED, make_demo_asset
from unimate_jax.preview import PreviewError, render_frames, render_preview, save_contact_sheet

FRAMES = 60


@pytest.fixture(scope="module")
def scene():
    asset = make_demo_asset()
    rig = zoo.make_rig("quadruped", np.random.default_rng(DEMO_SEED), ["mixamo"])
    walk = zoo.make_clip(rig, "walk", np.random.default_rng(1), frames=FRAMES).animation
    assert walk.skeleton.names == asset.skeleton.names
    return asset, walk


def test_gif_has_every_frame_and_shows_something(scene, tmp_path, capfd):
    asset, walk = scene
    had_pyplot = "matplotlib.pyplot" in sys.modules
    out = render_preview(tmp_path / "walk.gif", walk, asset, title="A fox walks forward.")
    assert out == tmp_path / "walk.gif"
    assert capfd.readouterr().out == ""
    with Image.open(out) as gif:
        assert gif.n_frames == FRAMES and gif.size == (320, 320)
        gif.seek(FRAMES // 2)
        frame = np.asarray(gif.convert("RGB"), np.float64)
    assert frame.std() > 20  # mesh, bones and grid on white, not a blank canvas
    assert (np.abs(frame - frame.mean(-1, keepdims=True)).max(-1) > 30).mean() > 0.05  # the orange body
    assert [p.name for p in tmp_path.iterdir()] == ["walk.gif"]  # no temp file left behind
    assert had_pyplot or "matplotlib.pyplot" not in sys.modules  # no pyplot global state


def test_moving_root_moves_the_ground_not_the_character(scene):
    _, walk = scene
    root = walk.root_positions.copy()
    root[:, [0, 2]] = root[0, [0, 2]]  # same pose and bobbing, no travel
    still = walk.replace(root_positions=root)
    assert np.ptp(walk.root_positions[:, 2]) > 10  # the walk really travels along +z
    moving = render_frames(walk, frames=(0, FRAMES - 1))
    fixed = render_frames(still, frames=(0, FRAMES - 1))
    assert moving[0].shape == (320, 320, 3) and moving[0].dtype == np.uint8
    np.testing.assert_array_equal(moving[0], fixed[0])  # same pose, same view at the start
    diff = np.abs(moving[1].astype(int) - fixed[1].astype(int)).max(-1) > 30
    assert diff.mean() > 0.005  # the grid slid under the walker
    # The camera follows the root: the skeleton (blue bones) stays where it was.
    blue = [np.argwhere((im[..., 2].astype(int) - im[..., 0]) > 80).mean(0) for im in (moving[1], fixed[1])]
    np.testing.assert_allclose(blue[0], blue[1], atol=3.0)


def test_contact_sheet_and_frame_errors(scene, tmp_path):
    asset, walk = scene
    path = save_contact_sheet(tmp_path / "sheet.png", walk, asset, frames=(0, 30, 59))
    with Image.open(path) as im:
        assert im.size == (3 * 320, 320)
    with pytest.raises(PreviewError, match="outside"):
        render_frames(walk, frames=(FRAMES,))
    with pytest.raises(PreviewError, match=".png"):
        save_contact_sheet(tmp_path / "sheet.jpg", walk)
    other = make_demo_asset(seed=DEMO_SEED + 1)
    if other.skeleton.num_joints != asset.skeleton.num_joints:
        with pytest.raises(PreviewError, match="joints"):
            render_frames(walk, other)


def test_bad_suffix_and_missing_ffmpeg(scene, tmp_path, monkeypatch):
    _, walk = scene
    with pytest.raises(PreviewError, match=r"\.gif or \.mp4"):
        render_preview(tmp_path / "walk.webm", walk)
    monkeypatch.setattr(preview.shutil, "which", lambda name: None)
    with pytest.raises(PreviewError, match="install ffmpeg"):
        render_preview(tmp_path / "walk.mp4", walk)
    assert list(tmp_path.iterdir()) == []


def test_failed_render_keeps_the_old_file(scene, tmp_path, monkeypatch):
    _, walk = scene
    out = tmp_path / "walk.gif"
    out.write_bytes(b"previous preview")
    draw = preview._Scene.draw

    def broken(self, f):
        if f == 5:
            raise RuntimeError("render crashed")
        draw(self, f)

    monkeypatch.setattr(preview._Scene, "draw", broken)
    with pytest.raises(RuntimeError, match="render crashed"):
        render_preview(out, walk)
    assert out.read_bytes() == b"previous preview"
    assert [p.name for p in tmp_path.iterdir()] == ["walk.gif"]


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg not installed")
def test_mp4_with_ffmpeg(scene, tmp_path, capfd):
    _, walk = scene
    out = render_preview(tmp_path / "walk.mp4", walk, fps=24)
    assert capfd.readouterr() == ("", "")
    assert out.read_bytes()[4:8] == b"ftyp"
    assert [p.name for p in tmp_path.iterdir()] == ["walk.mp4"]


# ----------------------------------------------------------------------------- unimate preview
def _orange(path) -> float:
    """Fraction of orange pixels (the skinned body: red > green > blue, unlike the blue bones,
    red joints and grey grid) in a GIF's middle frame."""
    with Image.open(path) as gif:
        gif.seek(gif.n_frames // 2)
        r, g, b = np.moveaxis(np.asarray(gif.convert("RGB"), np.float64), -1, 0)
    return float(((r - g > 20) & (g - b > 20)).mean())


def _cli(*args):
    """(exit code, stdout, stderr lines) of `unimate ARGS` in this process."""
    import contextlib
    import io as stdio

    from unimate_jax.cli import main

    out, err = stdio.StringIO(), stdio.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue().strip().splitlines()


@pytest.fixture(scope="module")
def clip_files(scene, tmp_path_factory):
    """The demo GLB with two clips of its own ("walk" 12 frames first, "still" 8 frames), and
    the walk as a BVH (no mesh)."""
    from conftest import DEMO_GLB
    from unimate_jax import io

    _, walk = scene
    folder = tmp_path_factory.mktemp("clips")
    still = walk.replace(rotations=np.repeat(walk.rotations[:1], 8, 0),
                         root_positions=np.repeat(walk.root_positions[:1], 8, 0), name="still")
    glb = folder / "fox.glb"
    io.add_animation(DEMO_GLB, glb, still, name="still")
    io.add_animation(glb, glb, walk.replace(rotations=walk.rotations[:12],
                                            root_positions=walk.root_positions[:12]), name="walk")
    bvh = folder / "walk.bvh"
    io.save_bvh(bvh, walk.replace(rotations=walk.rotations[:12],
                                  root_positions=walk.root_positions[:12]))
    return glb, bvh


def test_preview_command_draws_the_first_clip_without_importing_jax(clip_files, tmp_path):
    import subprocess

    glb, _ = clip_files
    out = tmp_path / "fox.gif"
    code = ("import sys; from unimate_jax.cli import main; rc = main(sys.argv[1:]);"
            "assert 'jax' not in sys.modules, 'preview imported jax'; sys.exit(rc)")
    res = subprocess.run([sys.executable, "-c", code, "preview", str(glb), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0] == ("clip: fox.glb animation 'walk': 12 frames at 30 fps (0.40 s), 28 joints, "
                        "drawn on the mesh of fox.glb (1684 vertices)")
    assert lines[-1] == f"wrote {out}" and lines[1].startswith("time: load ")
    with Image.open(out) as gif:
        assert gif.n_frames == 12  # the first animation (the one that plays), not "still"
    assert _orange(out) > 0.05
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fox.gif"]


def test_preview_command_other_clip_and_bvh_on_a_rig(clip_files, tmp_path):
    from conftest import DEMO_GLB

    glb, bvh = clip_files
    rc, out, err = _cli("preview", glb, "--clip", "still", "--out", tmp_path / "still.gif")
    assert rc == 0, err
    with Image.open(tmp_path / "still.gif") as gif:
        assert gif.n_frames == 8
    rc, out, err = _cli("preview", bvh, "--out", tmp_path / "bones.gif", "--title", "walk")
    assert rc == 0, err
    assert "drawn as a skeleton (no mesh; --asset RIG.glb draws one)" in out
    rc, out, err = _cli("preview", bvh, "--asset", DEMO_GLB, "--out", tmp_path / "mesh.gif")
    assert rc == 0, err
    assert "drawn on the mesh of demo_quadruped.glb (1684 vertices)" in out
    assert _orange(tmp_path / "bones.gif") < 0.01 < 0.05 < _orange(tmp_path / "mesh.gif")


def test_preview_command_errors_write_nothing(clip_files, tmp_path, monkeypatch):
    from conftest import CHICKEN_BVH

    glb, bvh = clip_files
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a glb")
    (tmp_path / "folder.gif").mkdir()
    cases = [
        ((tmp_path / "missing.bvh", "--out", tmp_path / "o.gif"), "missing.bvh: no such file"),
        ((tmp_path, "--out", tmp_path / "o.gif"), "is a folder"),
        ((bad, "--out", tmp_path / "o.gif"), "bad.glb: not a valid glTF/GLB file"),
        ((glb, "--out", tmp_path / "o.webm"), r"--out .*o.webm: previews are .gif or .mp4, got '.webm'"),
        ((glb, "--out", tmp_path / "folder.gif"), "folder.gif is a folder; give a file name"),
        ((glb, "--out", tmp_path / "no" / "o.gif"), "does not exist"),
        ((glb, "--clip", "run", "--out", tmp_path / "o.gif"), "no animation 'run'; it has 0: 'walk', 1: 'still'"),
        ((bvh, "--asset", CHICKEN_BVH, "--out", tmp_path / "o.gif"), "--asset .*Chicken_Walk.bvh: the clip .* is for another rig"),
        ((glb,), "the following arguments are required: --out"),
    ]
    monkeypatch.setattr(preview.shutil, "which", lambda name: None)  # no ffmpeg, even if installed
    cases.append(((glb, "--out", tmp_path / "o.mp4"), "needs ffmpeg on PATH"))
    import re

    for args, message in cases:
        rc, out, err = _cli("preview", *args)
        assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (args, err)
        assert re.search(message, err[0]), (message, err[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.glb", "folder.gif"]
