"""The `unimate` command line: help, inspect, one-line errors, lazy JAX import."""
import json
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
ASSET = ROOT / "unimate_jax" / "assets" / "truebones_chicken" / "Chicken_Walk.bvh"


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


def _main_one_line(args):
    """(exit code, stderr lines, stdout) of `unimate ARGS` run in this process."""
    import contextlib
    import io as stdio

    from unimate_jax.cli import main

    err, out = stdio.StringIO(), stdio.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main([str(a) for a in args])
    return rc, err.getvalue().strip().splitlines(), out.getvalue()


def test_model_info_counts_params_and_flops():
    out = run_cli("model-info", "--config", ROOT / "configs/tiny.py", "--frames", "8", "--joints", "10",
                  "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert (info["batch"], info["frames"], info["joints"]) == (1, 8, 16)  # 10 joints -> bucket 16
    import jax
    import numpy as np

    from unimate_jax.config_loading import load_config
    from unimate_jax.model.tadit import TADiT, param_shapes

    shapes = param_shapes(TADiT(load_config(str(ROOT / "configs/tiny.py")).model))
    assert info["params"] == sum(int(np.prod(x.shape)) for x in jax.tree.leaves(shapes))
    assert info["flops"] > 0
    text = run_cli("model-info", "--config", ROOT / "configs/tiny.py", "--frames", "8")
    assert text.returncode == 0 and f"params: {info['params']:,}" in text.stdout


def test_model_info_bad_config_is_one_line(tmp_path):
    rc, lines, _ = _main_one_line(["model-info", "--config", tmp_path / "nope.py"])
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: config file not found")


def test_bad_curation_variant_is_one_line(tmp_path):
    """An unknown curation variant: one line naming the spec, the bad token and the valid ones."""
    rc, lines, _ = _main_one_line(["preprocess", ASSET, "--out", tmp_path / "out",
                                   "--config", ROOT / "configs/curation.py:stric"])
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0] == (f"error: config {ROOT / 'configs/curation.py'}:stric: unknown curation variant 'stric'; "
                        "valid: lenient, no_filter, strict")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["existing file", "through a file"])
def test_zoo_out_onto_or_through_a_file_is_one_line(tmp_path, where):
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    out = blocker if where == "existing file" else blocker / "zoo"
    rc, lines, _ = _main_one_line(["zoo", "--out", out, "--families", "snake", "--clips-per-family", "1"])
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and "taken" in lines[0], lines
    assert blocker.read_text() == "not a folder"


@pytest.mark.parametrize("override, message", [
    ("model.num_heads=3", "not divisible by num_heads=3"),
    ("model.attention_impl=foo", "model.attention_impl is 'foo'; expected one of xla, fused"),
    ("model.d_model=34", "per-head dim 17 must be even"),  # 2 heads of 17: no RoPE pairs
])
def test_train_validates_the_model_after_set_overrides(tmp_path, override, message):
    """An impossible `--set` is one `error:` line before any data or model is built."""
    rc, lines, _ = _main_one_line(["train", "--config", ROOT / "configs/tiny.py",
                                   "--workdir", tmp_path / "w", "--set", override])
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert message in lines[0], lines
    assert not (tmp_path / "w").exists()


def test_multi_word_flags_are_kebab_case_only():
    from unimate_jax.cli import train

    parser = train.build_parser()
    base = ["--config", "c.py", "--workdir", "w"]
    new = parser.parse_args(base + ["--coordinator-address", "h:1", "--num-processes", "2", "--process-id", "1"])
    assert (new.coordinator_address, new.num_processes, new.process_id) == ("h:1", 2, 1)
    rc, lines, _ = _main_one_line(["train", *base, "--num_processes", "2"])
    assert rc == 2 and len(lines) == 1, lines
    assert "unrecognized argument --num_processes (did you mean --num-processes?)" in lines[0], lines
    # every multi-word flag of every `unimate` command is kebab-case, with no other spelling
    from unimate_jax.cli import COMMANDS, command
    for name in COMMANDS:
        for flags in _long_flags(command(name)):
            assert all("_" not in flag for flag in flags), f"unimate {name}: {flags}"


def test_unknown_flags_are_named_with_the_nearest_valid_one():
    """`--promt walks`: the typo and its fix, not "the following arguments are required:
    --prompt"; on every command, for a misspelt flag of its own (two inner letters swapped)."""
    rc, lines, _ = _main_one_line(["animate", "--asset", ASSET, "--promt", "walks", "--out", "x.bvh"])
    assert rc == 2 and lines == ["error: unimate animate: unrecognized argument --promt (did you "
                                 "mean --prompt?) (see unimate animate --help)"], lines
    rc, lines, _ = _main_one_line(["animat", "--help"])
    assert rc == 2 and lines[0].startswith("error: unknown command 'animat' (did you mean 'animate'?)")
    from unimate_jax.cli import COMMANDS, command
    for name in COMMANDS:
        flag = max((f for flags in _long_flags(command(name)) for f in flags), key=len)
        i = next(i for i in range(3, len(flag) - 1) if flag[i] != flag[i + 1])
        typo = flag[:i] + flag[i + 1] + flag[i] + flag[i + 2:]
        rc, lines, _ = _main_one_line([name, typo])
        assert rc == 2 and len(lines) == 1, (name, lines)
        assert f"unrecognized argument {typo} (did you mean {flag}?)" in lines[0], (name, lines)


def _long_flags(main):
    """The long spellings of each option of a command's `main(argv)` (its parsers, built by
    calling `--help` with argparse patched to record them)."""
    import argparse
    import contextlib
    import io as stdio

    seen = []
    original = argparse.ArgumentParser.parse_args

    def record(self, args=None, namespace=None):
        for action in self._actions:
            longs = [o for o in action.option_strings if o.startswith("--")]
            if longs and longs[0] != "--help":
                seen.append(longs)
        raise SystemExit(0)

    argparse.ArgumentParser.parse_args = record
    try:
        with contextlib.redirect_stdout(stdio.StringIO()), pytest.raises(SystemExit):
            main(["--help"])
    finally:
        argparse.ArgumentParser.parse_args = original
    return seen
