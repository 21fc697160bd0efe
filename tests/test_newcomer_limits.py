"""Issue 33 ("what a newcomer hits on a fresh clone"), items 5 and 7: rough seams get a
`note:` line and the join blend is damped; the README's limits show the chicken's figures.

CLI commands run in-process (`unimate_jax.cli.main`) on the tiny random model with 2 steps.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import CHICKEN_BVH, ROOT, run_command, tiny_args
from unimate_jax import applications as apps
from unimate_jax import io
from unimate_jax.animation import Animation
from unimate_jax.applications import expansion


# ----------------------------------------------------------------------------- item 5: seams
def test_a_rough_seam_gets_a_note_with_what_to_try(capsys):
    from unimate_jax.cli.applications import note_rough_seams

    lines = note_rough_seams("seam", "clip 0", [60, 100, 140], [2.0, 0.27, apps.JOIN_BAR])
    err = capsys.readouterr().err
    assert len(lines) == 1 and err.splitlines() == lines  # only the seam above the bar
    line = lines[0]
    assert line.startswith("note: the seam at frame 60 (clip 0) is rougher than the clip's own")
    assert "2.00x" in line and all(flag in line for flag in ("--overlap", "--blend", "--seed"))


@pytest.mark.parametrize("chain", [False, True])
def test_every_printed_ratio_above_the_bar_has_its_note(capsys, tiny_model, tmp_path, chain):
    """The tiny random model's seams are jitter, so some are above JOIN_BAR and some below: a note
    for each one above, none for the others, in a long clip and a --chain."""
    args = (["--prompt", "walks", "--prompt", "jumps", "--prompt", "turns", "--chain", "--frames", 8,
             "--overlap", 2] if chain else ["--prompt", "walks", "--frames", 32])
    rc, out, err = run_command(capsys, "animate", "--asset", CHICKEN_BVH, *args, "--out",
                       tmp_path / "c.bvh", "--quiet", "--seed", 3, *tiny_args(tiny_model))
    assert rc == 0, err
    line = next(l for l in out.splitlines() if l.startswith("joins (" if chain else "seams ("))
    frames = [int(x) for x in re.search(r"at frames \[([\d, ]+)\]", line).group(1).split(",")]
    ratios = [float(x) for x in line.rsplit("= ", 1)[1].split(",")]
    notes = [l for l in err.splitlines() if l.startswith("note: the ")]
    rough = [b for b, x in zip(frames, ratios) if x > apps.JOIN_BAR]
    assert [int(re.search(r"at frame (\d+)", n).group(1)) for n in notes] == rough
    assert len(ratios) == (2 if chain else len(frames))


def _spiky_segment():
    """A 30-frame clip of the chicken rig standing still, except the root drops 20 units in the
    last held frame (frame 9): the small model's one-frame jitter at the end of a window."""
    skel = io.load_bvh(CHICKEN_BVH).skeleton
    t = 30
    q = np.zeros((t, skel.num_joints, 4))
    q[..., 0] = 1.0
    root = np.repeat(skel.offsets[:1], t, 0).astype(float)
    root[9, 1] -= 20.0
    return Animation(skel, q, root, 30.0)


def test_the_damped_join_blend_does_not_integrate_a_velocity_spike():
    seg = _spiky_segment()
    y0 = seg.root_positions[0, 1]
    lin = expansion.blend_join(seg, 10, 10).root_positions[:, 1] - y0  # the default: linear
    damp = expansion.blend_join(seg, 10, 10, damped=True).root_positions[:, 1] - y0
    # Both continue the held motion's value and velocity at the join (frame 10 = 9 + (9 - 8)),
    # and their first two generated frames are the same.
    np.testing.assert_allclose([lin[10], damp[10]], [-40.0, -40.0], atol=1e-9)
    np.testing.assert_allclose(lin[11], damp[11], atol=1e-9)
    # The linear continuation keeps falling for 4 more frames, to ~4x the spike; the damped one
    # turns at the third generated frame; both untouched from the end of the blend on.
    assert lin[10:20].min() < -75.0 and damp[10:20].min() > -62.0
    assert np.argmin(damp) == 12 and abs(damp[14]) < 0.6 * abs(lin[14])
    np.testing.assert_array_equal(lin[20:], damp[20:])
    np.testing.assert_array_equal(damp[:10], seg.root_positions[:10, 1] - y0)


def test_the_bench_compares_the_blends():
    text = (ROOT / "benchmarks" / "bench_seams.py").read_text()
    assert "DAMPED_BLEND" in text and "linear" in text and "damped" in text
    doc = (ROOT / "docs" / "applications.md").read_text()
    assert "benchmarks/bench_seams.py" in doc and "note: the seam at frame" in doc


# ----------------------------------------------------------------------------- item 7: limits
def test_the_readme_shows_what_the_model_does_to_the_chicken():
    readme = (ROOT / "README.md").read_text()
    strip = ROOT / "docs" / "chicken_limits.png"
    assert "docs/chicken_limits.png" in readme and strip.exists()
    assert strip.stat().st_size < 300_000
    assert "rough, stiff approximation" not in readme
    for figure in ("17.6", "19.5"):
        assert figure in readme
    assert (ROOT / "benchmarks" / "chicken_limits.py").exists()
