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
