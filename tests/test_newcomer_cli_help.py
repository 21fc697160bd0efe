"""Issue 33 ("what a newcomer hits on a fresh clone"), item 8: --seed and --joints have help that
says what they do, --frames says what really works, model-info --joints names the bucket,
--quiet is a general option of animate, a contact sheet draws the whole mesh.

CLI commands run in-process (`unimate_jax.cli.main`) on the tiny random model with 2 steps.
"""
from __future__ import annotations

import re

import numpy as np
import pytest
from PIL import Image

from conftest import DEMO_GLB, ROOT, help_text, run_command, tiny_args
from unimate_jax import applications as apps
from unimate_jax import io
from unimate_jax.animation import Animation


# ----------------------------------------------------------------------------- item 8
@pytest.mark.parametrize("command", ["animate", "inbetween", "edit", "transfer", "zoo", "train-judge"])
def test_seed_has_help(capsys, command):
    text = help_text(capsys, command)
    m = re.search(r"--seed SEED\s+(\S.*)", text)
    assert m and m.group(1).startswith("random seed"), text


def test_joints_help_explains_plus(capsys):
    text = " ".join(help_text(capsys, "edit").split())
    assert "a name ending in '+' adds that joint's descendants" in text


def test_frames_1_says_what_works(capsys, tiny_model, tmp_path):
    rc, _, err = run_command(capsys, "animate", "--asset", DEMO_GLB, "--prompt", "walks", "--out",
                     tmp_path / "a.glb", "--frames", 1, *tiny_args(tiny_model))
    (line,) = [l for l in err.splitlines() if l.startswith("error:")]
    assert rc == 2 and "[2, " not in line
    assert "must be at least 2" in line and "chained windows" in line
    # --single-window past 4 windows (tiny model: 8 frames, at most 32) says to drop it.
    rc, _, err = run_command(capsys, "animate", "--asset", DEMO_GLB, "--prompt", "walks", "--out",
                     tmp_path / "a.glb", "--frames", 33, "--single-window", *tiny_args(tiny_model))
    (line,) = [l for l in err.splitlines() if l.startswith("error:")]
    assert rc == 2 and "[2, " not in line
    assert "--single-window takes one window of 2 to 32 frames" in line
    assert "drop --single-window" in line
    text = " ".join(help_text(capsys, "animate").split())
    assert "at least 2" in text and "at most 4x the model's: 240" in text


def test_model_info_says_the_joints_are_padded_to_a_bucket(capsys):
    rc, out, err = run_command(capsys, "model-info", "--config", ROOT / "configs/tiny.py", "--frames", 8,
                       "--joints", 10)
    assert rc == 0, err
    assert "J=16" in out and "joints: 10 requested, padded up to joint bucket 16" in out
    text = " ".join(help_text(capsys, "model-info").split())
    assert "next joint bucket up" in text


def test_quiet_is_a_general_option_of_animate(capsys):
    text = help_text(capsys, "animate")
    sections = re.split(r"\n(?=\S[^\n]*:\n)", text)
    long = next(s for s in sections if s.startswith("expansion and long clips"))
    general = next(s for s in sections if s.startswith("options:") or s.startswith("optional arguments:"))
    assert "--quiet" not in long and "--quiet" in general


def test_a_contact_sheet_draws_the_whole_mesh(tmp_path):
    """The transfer .png sheet of the demo GLB draws every one of its 3232 triangles (a subset
    of 2000 left speckle holes in the mesh): the sheet's row equals the full render."""
    from unimate_jax.preview import render_frames

    asset = io.load(DEMO_GLB)
    assert len(asset.faces) > 2000
    skel = asset.skeleton
    q = np.zeros((3, skel.num_joints, 4))
    q[..., 0] = 1.0
    clip = Animation(skel, q, np.repeat(skel.offsets[:1], 3, 0), 30.0)
    sheet = np.asarray(Image.open(apps.side_by_side(tmp_path / "sheet.png", [clip], [asset],
                                                    ["demo"])).convert("RGB"))
    full = render_frames(clip, asset, [0, 1, 2], title="demo", max_faces=len(asset.faces))
    np.testing.assert_array_equal(sheet, np.concatenate(full, axis=1))
