"""The `unimate` command line: help, inspect, one-line errors, lazy JAX import."""
import json
import pathlib
import subprocess
import sys

import pytest

ASSET = pathlib.Path(__file__).resolve().parents[1] / "unimate_jax" / "assets" / "truebones_chicken" / "Chicken_Walk.bvh"


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "unimate_jax.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def test_help_lists_every_command():
    from unimate_jax.cli import COMMANDS

    out = run_cli("--help")
    assert out.returncode == 0
    for name in COMMANDS:
        assert name in out.stdout


def test_inspect_bundled_clip_without_importing_jax():
    code = ("import sys; from unimate_jax.cli import main; rc = main(['inspect', sys.argv[1]]);"
            "assert 'jax' not in sys.modules, 'inspect imported jax'; sys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code, str(ASSET)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "41 joints" in out.stdout
    assert "90 frames at 30 fps" in out.stdout
    assert "facing pair: thigh" in out.stdout


def test_inspect_json():
    out = run_cli("inspect", ASSET, "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["joints"] == 41 and len(info["skeleton"]) == 41
    assert info["animations"][0]["frames"] == 90
    assert info["facing_pair"]["right"] == "Bip01_R_Thigh"
    assert info["facing_pair"]["left"] == "Bip01_L_Thigh"
    std = {row["name"]: row["standard_name"] for row in info["skeleton"]}
    assert std["Bip01_R_Thigh"] == "Right Thigh" and std["BN_Tail_01"] == "Tail"


@pytest.mark.parametrize("content, suffix", [
    ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 7 Xposition\n", ".bvh"),
    ("not a glb at all", ".glb"),
    ("hello", ".txt"),
])
def test_bad_files_give_one_line_errors(tmp_path, content, suffix):
    path = tmp_path / f"bad{suffix}"
    path.write_text(content)
    out = run_cli("inspect", path)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "bad" in lines[0]


def test_missing_file_and_unknown_command(tmp_path):
    out = run_cli("inspect", tmp_path / "missing.bvh")
    assert out.returncode == 2 and "Traceback" not in out.stderr and "missing.bvh" in out.stderr
    out = run_cli("frobnicate")
    assert out.returncode == 2 and "unknown command" in out.stderr


@pytest.mark.parametrize("args", [["inspect"], ["animate", "--asset", "x.glb"], ["sample"],
                                  ["export", "--workdir", "w"], ["inspect", ASSET, "--frobnicate"]])
def test_argument_errors_are_one_line_with_exit_code_2(args):
    from unimate_jax.cli import main

    import contextlib
    import io as stdio

    err = stdio.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    lines = err.getvalue().strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: unimate "), lines
