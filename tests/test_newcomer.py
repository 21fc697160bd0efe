"""What a newcomer hits on a fresh clone (issue 33): each bad input is one `error:` line (exit 2)
that names the file and what to do, a cut-off BVH is one `note:` line, GIF previews play at the
clip's speed, `inspect` on a folder says it is one.

The commands run in-process through `unimate_jax.cli.main`; every error comes before sampling
(the model-file errors when the file is read), so no test samples a clip.
"""
from __future__ import annotations

import json
import re
import shlex
import warnings

import numpy as np
import pytest
from PIL import Image

from conftest import CHICKEN_BVH, DEMO_GLB, ROOT, make_random_animation
from unimate_jax.cli import main
from unimate_jax.inference import model_file
from unimate_jax.inference.bundled import DEFAULT_MODEL

OFFICIAL = ROOT / "tests" / "data" / "official" / "mixamo_f60"
OFFICIAL_PT = OFFICIAL / "checkpoints" / "checkpoint_step_100000.pt"


def run(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_error(rc, err) -> str:
    """The single `error:` line of a refused command (exit 2, no traceback, nothing else on stderr
    but a progress line)."""
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert rc == 2 and len(lines) == 1, err
    assert "Traceback" not in err, err
    return lines[0]


def command_line(kind: str, checkpoint, tmp_path) -> list:
    """`unimate KIND ... --checkpoint CHECKPOINT` with inputs that are fine otherwise."""
    if kind == "animate":
        return ["animate", "--asset", DEMO_GLB, "--prompt", "walks", "--out", tmp_path / "a.glb",
                "--checkpoint", checkpoint, "--frames", 8]
    if kind == "sample":
        pairs = tmp_path / "pairs.jsonl"
        pairs.write_text(json.dumps({"asset": str(DEMO_GLB), "prompt": "walks", "frames": 8}) + "\n")
        return ["sample", "--pairs", pairs, "--out", tmp_path / "clips", "--checkpoint", checkpoint]
    return ["evaluate", "--config", "zoo_heldout:tiny", "--checkpoint", checkpoint,
            "--out", tmp_path / "eval"]


# ------------------------------------------------------------------- damaged model files

@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    """A converted released model (`unimate convert` of the committed mixamo fixture)."""
    from unimate_jax.official.convert import convert

    return convert(OFFICIAL, tmp_path_factory.mktemp("converted") / "mixamo.npz")


def _truncated(src, dst, size=None):
    data = src.read_bytes()
    dst.write_bytes(data[:size or len(data) // 2])
    return dst


@pytest.mark.parametrize("kind", ["animate", "sample", "evaluate"])
@pytest.mark.parametrize("damage", ["truncated_bundled", "truncated_converted", "text", "empty"])
def test_a_damaged_model_file_is_one_error_line(capsys, tmp_path, converted, kind, damage):
    bad = tmp_path / "model.npz"
    if damage == "truncated_bundled":     # the issue's `head -c 1000000`
        _truncated(DEFAULT_MODEL, bad, 1_000_000)
    elif damage == "truncated_converted":
        _truncated(converted, bad)
    elif damage == "text":
        bad.write_text("this is not a model\n")
    else:
        bad.write_bytes(b"")
    rc, _, err = run(capsys, *command_line(kind, bad, tmp_path))
    line = one_error(rc, err)
    assert str(bad) in line, line
    expected = {"text": "is not a unimate model file (not an .npz archive)",
                "empty": "is empty"}.get(damage, "is damaged or truncated")
    assert expected in line, line
    assert "pickle" not in line and "BadZipFile" not in line, line
    assert not (tmp_path / "a.glb").exists()


def test_a_converted_file_damaged_inside_names_the_file(converted, tmp_path):
    """A flipped byte inside a stored tensor: the archive opens, its CRC check fails on read."""
    from unimate_jax.official.model_file import OfficialModelFileError, load

    data = bytearray(converted.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 8] = bytes(255 - b for b in data[middle:middle + 8])
    bad = tmp_path / "flipped.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(OfficialModelFileError, match=re.escape(f"{bad} is damaged")):
        load(bad)


def test_model_family_says_paper_of_a_damaged_file_instead_of_raising(tmp_path, converted):
    from unimate_jax.cli.common import model_family

    assert model_family(converted) == "released"
    assert model_family(_truncated(converted, tmp_path / "cut.npz")) == "paper"
    assert model_family(_truncated(DEFAULT_MODEL, tmp_path / "cut2.npz", 1_000_000)) == "paper"


def test_an_npz_without_meta_and_an_npy_are_not_model_files(tmp_path):
    np.savez(tmp_path / "foreign.npz", weights=np.zeros(3))
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(model_file.ModelFileError, match="without a 'meta' record"):
        model_file.load(tmp_path / "foreign.npz")
    with pytest.raises(model_file.ModelFileError, match="not an .npz archive"):
        model_file.load(tmp_path / "array.npy")


# ------------------------------------------------------------- official checkpoints, `default`

@pytest.mark.parametrize("kind", ["animate", "sample"])
@pytest.mark.parametrize("given", ["folder", "pt"])
def test_an_official_checkpoint_gives_the_convert_command_that_works(capsys, tmp_path,
                                                                     monkeypatch, kind, given):
    """The error quotes a `unimate convert` line; running it makes a model file that loads."""
    monkeypatch.chdir(tmp_path)
    rc, stdout, err = run(capsys, *command_line(kind, OFFICIAL if given == "folder" else OFFICIAL_PT,
                                                tmp_path))
    line = one_error(rc, err)
    assert "official UniMate" in line and "stats.json" not in line and "'meta'" not in line, line
    quoted = re.search(r"`(unimate convert [^`]+)`", line)
    assert quoted, line
    argv = shlex.split(quoted.group(1))
    assert argv[:3] == ["unimate", "convert", str(OFFICIAL)], argv
    assert ("--step" in argv) == (given == "pt")
    assert not (tmp_path / "clips").exists() and stdout == ""   # refused before any work
    rc, _, err = run(capsys, *argv[1:])
    assert rc == 0, err
    out = argv[argv.index("--out") + 1]
    assert f"--checkpoint {out}" in line
    from unimate_jax.official.model_file import read_meta

    assert read_meta(tmp_path / out)["family"] == "mixamo_f60"


def test_evaluate_names_an_official_pt_as_one_to_convert(capsys, tmp_path):
    rc, _, err = run(capsys, *command_line("evaluate", OFFICIAL_PT, tmp_path))
    line = one_error(rc, err)
    assert "official UniMate checkpoint" in line and f"unimate convert {OFFICIAL} " in line, line


def test_a_pt_outside_an_experiment_folder_says_what_convert_takes(tmp_path):
    pt = tmp_path / "weights.pt"
    pt.write_bytes(b"PK\x03\x04 a torch zip")
    with pytest.raises(model_file.ModelFileError, match="unimate convert EXP_DIR --out MODEL.npz"):
        model_file.resolve(pt)


def test_checkpoint_default_is_the_bundled_model(capsys, tmp_path):
    """`animate --checkpoint default` loads the bundled model (an overlong prompt then stops it
    before sampling); the library's `resolve` takes the word too."""
    rc, stdout, err = run(capsys, "animate", "--asset", DEMO_GLB, "--prompt", "walks " * 40,
                          "--out", tmp_path / "a.glb", "--checkpoint", "default", "--frames", 8)
    line = one_error(rc, err)
    assert "model file not found" not in line and "tokens" in line, line
    assert f"checkpoint: {DEFAULT_MODEL} " in stdout
    assert model_file.resolve("default").source == str(DEFAULT_MODEL)


# ------------------------------------------------------------------------------ cut-off BVH

def _cut_bvh(tmp_path, keep: int, declared: int = 60):
    """The chicken walk with `declared` in its header and only `keep` motion lines."""
    text = CHICKEN_BVH.read_text()
    head, motion = text.split("MOTION\n", 1)
    lines = motion.splitlines()
    frame_lines = lines[2:]
    path = tmp_path / "cut.bvh"
    path.write_text(head + "MOTION\n" + f"Frames: {declared}\n" + lines[1] + "\n"
                    + "\n".join(frame_lines[:keep]) + "\n")
    return path


def test_a_cut_off_bvh_is_one_note_line(capsys, tmp_path):
    path = _cut_bvh(tmp_path, 39)
    rc, stdout, err = run(capsys, "inspect", path)
    assert rc == 0, err
    assert err.splitlines() == [f"note: {path} has 39 complete motion lines, the header says 60; "
                                "reading 39"], err
    assert "39 frames at 30 fps" in stdout


def test_the_library_warns_with_the_numbers_and_stays_a_user_warning(tmp_path):
    from unimate_jax.io.bvh import FrameCountWarning, load_bvh

    path = _cut_bvh(tmp_path, 39)
    with pytest.warns(UserWarning) as record:
        assert load_bvh(path).num_frames == 39
    (w,) = [r.message for r in record if isinstance(r.message, FrameCountWarning)]
    assert (w.lines, w.declared, w.path) == (39, 60, str(path))


def test_other_warnings_are_left_to_python(capsys, tmp_path, monkeypatch):
    """Only the package's own warnings become notes: a foreign one keeps Python's handling."""
    from unimate_jax.cli import inspect as inspect_cli

    def noisy(argv):
        warnings.warn("from elsewhere", RuntimeWarning)
        return 0

    monkeypatch.setattr(inspect_cli, "main", noisy)
    with pytest.warns(RuntimeWarning, match="from elsewhere"):
        assert main(["inspect", "x.bvh"]) == 0
    assert "note:" not in capsys.readouterr().err


@pytest.mark.parametrize("cut", ["Yrotatio", "OFFSET 0", "JOINT ", "End Site"])
def test_a_bvh_cut_inside_the_hierarchy_says_the_file_ends_there(capsys, tmp_path, cut):
    text = CHICKEN_BVH.read_text()
    full = text[:text.index("MOTION")]
    end = full.index(cut, len(full) // 3) + len(cut)   # a cut in the middle of the hierarchy
    path = tmp_path / "cut.bvh"
    path.write_text(text[:end])
    last = text[:end].count("\n") + 1
    rc, _, err = run(capsys, "inspect", path)
    line = one_error(rc, err)
    assert line.startswith(f"error: {path}:{last}: the file ends inside the hierarchy at line {last}"), line
    assert "unknown channel" not in line and "expected a number" not in line, line


# ---------------------------------------------------------------------------- GIF previews

@pytest.mark.parametrize("fps,frames", [(30.0, 12), (24.0, 10), (60.0, 12)])
def test_gif_delays_add_up_to_the_clip(capsys, tmp_path, fps, frames):
    """`unimate preview` of a BVH: GIF delays are whole centiseconds, so 30 fps alternates 30 and
    40 ms; above 50 fps frames are dropped (browsers slow delays under 20 ms to 100 ms)."""
    from unimate_jax.io import save_bvh

    clip = tmp_path / "clip.bvh"
    save_bvh(clip, make_random_animation(3, num_joints=6, num_frames=frames, fps=fps))
    rc, _, err = run(capsys, "preview", clip, "--out", tmp_path / "clip.gif")
    assert rc == 0, err
    with Image.open(tmp_path / "clip.gif") as gif:
        delays = []
        for k in range(gif.n_frames):
            gif.seek(k)
            delays.append(gif.info["duration"])
    step = 2 if fps > 50 else 1
    assert len(delays) == len(range(0, frames, step))
    assert min(delays) >= 20 and all(d % 10 == 0 for d in delays), delays
    assert abs(sum(delays) - 1000 * len(delays) * step / fps) <= 5, delays
    if fps == 30.0:
        assert sorted(set(delays)) == [30, 40] and sum(delays) == 400, delays


# ------------------------------------------------------------------------- inspect a folder

def test_inspect_on_a_folder_says_it_is_one_and_what_it_takes(capsys, tmp_path):
    (tmp_path / "walk.bvh").write_text(CHICKEN_BVH.read_text())
    rc, stdout, err = run(capsys, "inspect", tmp_path)
    line = one_error(rc, err)
    assert line.startswith(f"error: {tmp_path} is a folder"), line
    assert ".bvh, .glb, .gltf or .fbx file" in line and str(tmp_path / "walk.bvh") in line, line
    assert "unsupported file type" not in line and stdout == ""
