"""`unimate inbetween / edit / transfer` and `unimate animate --keyframes-from/--at/--chain` end
to end on the tiny random model (in-process through `cli.main`, so compiles are shared)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CHICKEN_BVH, DEMO_GLB
from unimate_jax import io, joint_groups, kinematics
from unimate_jax.cli import main

SIZE = 50.0  # about the chicken's topology diameter, in its BVH units


def run(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def common(tiny_model):
    return ("--checkpoint", tiny_model, "--steps", 2)


@pytest.fixture(scope="module")
def walk():
    """The chicken walk as the rig holds it (rotations + root path on the BVH's OFFSETs)."""
    return io.load_bvh(CHICKEN_BVH).replace(local_translations=None)


@pytest.fixture(scope="module")
def wiggle_glb(tmp_path_factory):
    """The demo GLB with a 20-frame animation appended."""
    from test_applications import _demo_clip_glb

    return _demo_clip_glb(tmp_path_factory.mktemp("wiggle"))


def positions(path, clip=-1):
    asset = io.load(path)
    return kinematics.world_positions(asset.animations[clip].replace(local_translations=None))


def test_animate_keyframes_from_a_bvh(capsys, tiny_model, tmp_path, walk):
    out = tmp_path / "keys.bvh"
    rc, stdout, err = run(capsys, "animate", "--asset", CHICKEN_BVH, "--prompt", "jumps", "--out", out,
                          "--frames", 8, "--keyframes-from", CHICKEN_BVH, "--at", "0,3,7",
                          *common(tiny_model))
    assert rc == 0, err
    assert "held: 123 of 328 (frame, joint) entries" in stdout and f"wrote {out}" in stdout
    got, ref = positions(out), kinematics.world_positions(walk)
    np.testing.assert_allclose(got[[0, 3, 7]], ref[[0, 3, 7]], atol=1e-5 * SIZE)
    assert np.abs(got[[1, 2, 4]] - ref[[1, 2, 4]]).max() > 1e-3


def test_animate_rest_keyframes_on_a_glb(capsys, tiny_model, tmp_path):
    out = tmp_path / "rest.glb"
    rc, stdout, err = run(capsys, "animate", "--asset", DEMO_GLB, "--prompt", "jumps", "--out", out,
                          "--frames", 8, "--keyframes-from", "rest", "--at", "0,7", *common(tiny_model))
    assert rc == 0, err
    asset = io.load_gltf(out)
    pos = kinematics.world_positions(asset.animations[-1])
    rest = asset.skeleton.rest_positions
    np.testing.assert_allclose(pos[[0, 7]], np.stack([rest, rest]), atol=1e-4 * asset.skeleton.diameter())


def test_inbetween_from_a_glb_clip(capsys, tiny_model, tmp_path, wiggle_glb):
    out = tmp_path / "between.glb"
    rc, stdout, err = run(capsys, "inbetween", "--asset", DEMO_GLB, "--from", wiggle_glb, "--at", "5,12",
                          "--prompt", "turns left", "--out", out, *common(tiny_model))
    assert rc == 0, err
    assert "source frames [5, 12] held at [0, 7] of 8 frames" in stdout
    got, ref = positions(out), positions(wiggle_glb)
    assert got.shape[0] == 8
    size = io.load_gltf(DEMO_GLB).skeleton.diameter()
    np.testing.assert_allclose(got[[0, 7]], ref[[5, 12]], atol=1e-4 * size)


def test_edit_keeps_the_other_joints(capsys, tiny_model, tmp_path, walk):
    out = tmp_path / "edit.bvh"
    rc, stdout, err = run(capsys, "edit", "--asset", CHICKEN_BVH, "--motion", CHICKEN_BVH,
                          "--joints", "upper_body", "--prompt", "flaps its wings", "--out", out,
                          "--start", 20, "--frames", 8, "--preview", tmp_path / "edit.gif",
                          *common(tiny_model))
    assert rc == 0, err
    assert "editing 11 of 41 joints (upper_body)" in stdout and "frames 20..27" in stdout
    skel = walk.skeleton
    kept = [j for j in range(skel.num_joints)
            if j not in joint_groups.group_joints(skel, "upper_body")]
    got, ref = positions(out), kinematics.world_positions(walk)[20:28]
    np.testing.assert_allclose(got[:, kept], ref[:, kept], atol=1e-5 * SIZE)
    assert (tmp_path / "edit.gif").is_file()


def test_animate_chain_makes_one_long_clip(capsys, tiny_model, tmp_path):
    out = tmp_path / "chain.bvh"
    rc, stdout, err = run(capsys, "animate", "--asset", CHICKEN_BVH, "--prompt", "walks forward",
                          "--prompt", "turns left", "--prompt", "jumps", "--chain", "--overlap", 2,
                          "--frames", 8, "--out", out, *common(tiny_model))
    assert rc == 0, err
    assert "chain: 3 segments of 8 frames, 2 held at each join (then 1 blended), 20 frames" in stdout
    assert "joins (sample 0) at frames [8, 14]: velocity jump / median frame-to-frame change = " in stdout
    assert io.load_bvh(out).num_frames == 20


def test_edit_of_a_motion_longer_than_the_window_runs_in_windows(capsys, tiny_model, tmp_path, walk):
    out = tmp_path / "long_edit.bvh"
    rc, stdout, err = run(capsys, "edit", "--asset", CHICKEN_BVH, "--motion", CHICKEN_BVH,
                          "--joints", "upper_body", "--prompt", "flaps its wings", "--out", out,
                          "--overlap", 2, "--blend", 4, *common(tiny_model))
    assert rc == 0, err
    assert "frames 0..89" in stdout
    assert "90 frames: 15 chained windows of 8 (starting at frames 0, 5, 11," in stdout
    assert "seams (clip 0) at frames [8, 13, 19," in stdout
    # One progress line per window on stderr, with the elapsed time.
    progress = [l for l in err.splitlines() if l.startswith("progress: window ")]
    assert len(progress) == 15 and progress[-1].startswith("progress: window 15/15: sampled 1 clip of 8 frames")
    assert progress[-1].endswith(" s elapsed")
    skel = walk.skeleton
    kept = [j for j in range(skel.num_joints) if j not in joint_groups.group_joints(skel, "upper_body")]
    got, ref = positions(out), kinematics.world_positions(walk)
    assert got.shape[0] == 90
    np.testing.assert_allclose(got[:, kept], ref[:, kept], atol=1e-5 * SIZE)


def test_animate_frames_beyond_the_window_chains_windows_of_the_prompt(capsys, tiny_model, tmp_path, walk):
    out = tmp_path / "long.bvh"
    rc, stdout, err = run(capsys, "animate", "--asset", CHICKEN_BVH, "--prompt", "walks forward",
                          "--frames", 20, "--out", out, "--quiet", *common(tiny_model))
    assert rc == 0, err
    assert "20 frames: 3 chained windows of 8 (starting at frames 0, 6, 12; 2 frames held" in stdout
    assert "seams (clip 0) at frames [8, 14]: velocity jump / median" in stdout
    assert "progress:" not in err  # --quiet
    assert io.load_bvh(out).num_frames == 20
    # Grounded as one clip: no frame below the floor of the chicken's own walk (the seam blends
    # are raised out of it too).
    from unimate_jax.post import motion_floor

    floor = motion_floor(kinematics.world_positions(walk))
    assert positions(out)[..., 1].min() >= floor - 1e-6 * SIZE
    # --single-window: the old single 20-frame window, no seams.
    one = tmp_path / "one.bvh"
    rc, stdout, err = run(capsys, "animate", "--asset", CHICKEN_BVH, "--prompt", "walks forward",
                          "--frames", 20, "--out", one, "--single-window", *common(tiny_model))
    assert rc == 0, err
    assert "chained windows" not in stdout and io.load_bvh(one).num_frames == 20
    assert "progress: sampled 1 clip of 20 frames in " in err


def _human_bvh(path):
    from unimate_jax.animation import Animation
    from unimate_jax.data import zoo

    skel = zoo.make_rig("biped", np.random.default_rng(0), ["mixamo"]).skeleton
    q = np.zeros((2, skel.num_joints, 4))
    q[..., 0] = 1.0
    io.save_bvh(path, Animation(skel, q, np.repeat(skel.offsets[:1], 2, 0), 30.0))
    return path


def test_transfer_writes_one_file_per_rig_and_a_preview(capsys, tiny_model, tmp_path):
    human = _human_bvh(tmp_path / "human.bvh")
    out = tmp_path / "out"
    rc, stdout, err = run(capsys, "transfer", "--motion", CHICKEN_BVH, "--assets", DEMO_GLB, human,
                          CHICKEN_BVH, "--out", out, "--frames", 8, *common(tiny_model))
    assert rc == 0, err
    assert "prompt: 'A chicken walks forward.' (caption of" in stdout
    assert "joint bucket 32: demo_quadruped.glb (28 joints), human.bvh" in stdout
    assert sorted(p.name for p in out.iterdir()) == ["Chicken_Walk.bvh", "demo_quadruped.glb",
                                                     "human.bvh", "preview.gif"]
    assert io.load_bvh(out / "human.bvh").num_frames == 8
    from PIL import Image

    with Image.open(out / "preview.gif") as im:  # the source motion and three rigs side by side
        assert im.size == (4 * 320, 320) and im.n_frames == 8


def _chain_bvh(path, joints):
    from test_animate_cli import _chain_bvh as make

    return make(path, joints)


@pytest.mark.parametrize("case", ["key_outside_source", "key_outside_clip", "other_rig",
                                  "missing_group", "unknown_joint", "no_prompt", "empty_prompt",
                                  "no_caption", "at_without_source", "inbetween_one_frame",
                                  "edit_past_end", "single_window_too_long", "overlap_too_big"])
def test_bad_input_is_one_error_line_and_keeps_existing_outputs(capsys, tiny_model, tmp_path,
                                                                wiggle_glb, case):
    out = tmp_path / "existing.bvh"
    out.write_bytes(b"precious")
    base = ["--checkpoint", tiny_model, "--steps", 1]
    animate = ["animate", "--asset", CHICKEN_BVH, "--out", out, "--frames", 8]
    edit = ["edit", "--asset", CHICKEN_BVH, "--motion", CHICKEN_BVH, "--out", out, "--frames", 8,
            "--prompt", "pecks"]
    args, expected = {
        "key_outside_source": (animate + ["--prompt", "jumps", "--keyframes-from", CHICKEN_BVH,
                                          "--at", "0,95"], "--at 95 is outside"),
        "key_outside_clip": (animate + ["--prompt", "jumps", "--keyframes-from", CHICKEN_BVH,
                                        "--at", "0,30"], "outside the 8-frame clip"),
        "other_rig": (["inbetween", "--asset", CHICKEN_BVH, "--from", wiggle_glb, "--at", "0,7",
                       "--prompt", "jumps", "--out", out], "another rig: it has 28 joints, the asset 41"),
        "missing_group": (edit + ["--joints", "fins"], "no 'fins' joints; groups on this rig: upper_body"),
        "unknown_joint": (edit + ["--joints", "head,Bip01_Wing"], "no joint is named 'Bip01_Wing'"),
        "no_prompt": (animate + ["--chain"], "the following arguments are required: --prompt"),
        "empty_prompt": (["transfer", "--prompt", " ", "--assets", CHICKEN_BVH, "--out", tmp_path / "o"],
                         "empty prompt"),
        "no_caption": (["transfer", "--motion", _chain_bvh(tmp_path / "lone.bvh", 4), "--assets",
                        CHICKEN_BVH, "--out", tmp_path / "o"], "no caption"),
        "at_without_source": (animate + ["--prompt", "jumps", "--at", "0,3"], "--at needs --keyframes-from"),
        "inbetween_one_frame": (["inbetween", "--asset", CHICKEN_BVH, "--from", CHICKEN_BVH, "--at", "5",
                                 "--prompt", "jumps", "--out", out], "needs a start and an end"),
        "edit_past_end": (edit + ["--joints", "head", "--start", 85], "runs past the 90 frames"),
        "single_window_too_long": (["edit", "--asset", CHICKEN_BVH, "--motion", CHICKEN_BVH,
                                    "--out", out, "--prompt", "pecks", "--joints", "head",
                                    "--single-window"],
                                   "the 90 frames of " + str(CHICKEN_BVH) + " from --start 0: "
                                   "--single-window takes one window of 2 to 32 frames"),
        "overlap_too_big": (["edit", "--asset", CHICKEN_BVH, "--motion", CHICKEN_BVH, "--out", out,
                             "--prompt", "pecks", "--joints", "head", "--overlap", 8],
                            "overlap must be in [1, 7]"),
    }[case]
    rc, stdout, err = run(capsys, *args, *base)
    lines = [l for l in err.strip().splitlines() if l.startswith("error:")]
    assert rc == 2 and len(lines) == 1, (case, err)
    assert "Traceback" not in err
    assert expected in lines[0], lines[0]
    assert out.read_bytes() == b"precious"
    assert not (tmp_path / "o").exists()
