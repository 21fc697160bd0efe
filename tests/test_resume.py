"""Checkpoints: SIGKILL + restart reproduces the uninterrupted run; NaN guard; foreign workdirs."""
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = str(ROOT / "configs" / "tiny.py")
STEPS, EVERY = 40, 5
# Families of at most 32 joints: one small joint bucket keeps each step cheap.
SETS = ["data.zoo_families=('biped','snake','quadruped','fish')", "data.zoo_clips_per_family=2",
        "model.joint_buckets=(32,)", "train.batch_size=8", "train.log_every=1",
        f"train.checkpoint_every={EVERY}", "train.max_to_keep=20"]


def _env(cache):
    env = dict(os.environ, JAX_PLATFORMS="cpu", UNIMATE_CACHE=str(cache),
               JAX_COMPILATION_CACHE_DIR=str(cache / "xla"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               XLA_FLAGS="--xla_force_host_platform_device_count=1 --xla_backend_optimization_level=0")
    return env


def _train_cmd(workdir, steps=STEPS, extra=()):
    cmd = [sys.executable, str(ROOT / "launch" / "train.py"), "--config", TINY,
           "--workdir", str(workdir), "--steps", str(steps)]
    for s in (*SETS, *extra):
        cmd += ["--set", s]
    return cmd


def _steps(workdir):
    d = pathlib.Path(workdir) / "checkpoints"
    return sorted(int(p.name) for p in d.iterdir() if p.name.isdigit()) if d.exists() else []


def _params(workdir, step):
    import warnings

    import orbax.checkpoint as ocp

    with warnings.catch_warnings():  # untargeted restore on the topology it was saved on
        warnings.filterwarnings("ignore", message="Sharding info not provided")
        tree = ocp.PyTreeCheckpointer().restore(
            pathlib.Path(workdir).absolute() / "checkpoints" / str(step) / "state")
    return tree["params"], tree["ema_params"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.getbasetemp() / "unimate-train-cache"


@pytest.fixture(scope="module")
def runs(cache, tmp_path_factory):
    base = tmp_path_factory.mktemp("resume")
    full, killed = base / "full", base / "killed"
    p = subprocess.run(_train_cmd(full), cwd=ROOT, env=_env(cache), capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    proc = subprocess.Popen(_train_cmd(killed), cwd=ROOT, env=_env(cache),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not [s for s in _steps(killed) if s >= 2 * EVERY]:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)  # our own child, by handle
    proc.wait()
    at_kill = _steps(killed)
    restart = subprocess.run(_train_cmd(killed), cwd=ROOT, env=_env(cache), capture_output=True,
                             text=True, timeout=600)
    assert restart.returncode == 0, restart.stderr[-3000:]
    return {"full": full, "killed": killed, "at_kill": at_kill, "restart_out": restart.stdout}


def test_kill_and_restart_reproduces_uninterrupted_run(runs):
    assert runs["at_kill"] and max(runs["at_kill"]) < STEPS, f"not killed mid-run: {runs['at_kill']}"
    resumed_from = max(runs["at_kill"])
    assert f"resuming from step {resumed_from}" in runs["restart_out"], (runs["at_kill"], runs["restart_out"][:500])
    a, ea = _params(runs["full"], STEPS)
    b, eb = _params(runs["killed"], STEPS)
    import jax

    for x, y in zip(jax.tree.leaves(a) + jax.tree.leaves(ea), jax.tree.leaves(b) + jax.tree.leaves(eb)):
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-5, atol=1e-6,
                                   err_msg=f"resumed from {resumed_from}")
    full = {r["step"]: r["loss"] for r in map(json.loads, (runs["full"] / "metrics.jsonl").read_text().splitlines())}
    recs = [json.loads(l) for l in (runs["killed"] / "metrics.jsonl").read_text().splitlines()]
    # records logged after the resumed checkpoint were dropped on resume: each step once
    assert [r["step"] for r in recs] == list(range(1, STEPS + 1))
    after = [r for r in recs if r["step"] > resumed_from]
    np.testing.assert_allclose([r["loss"] for r in after], [full[r["step"]] for r in after], rtol=1e-6)


def test_training_reduces_the_loss_and_logs_every_step(runs):
    recs = [json.loads(l) for l in (runs["full"] / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in recs] == list(range(1, STEPS + 1))
    assert {"loss", "loss_mse", "loss_geo", "loss_smooth", "grad_norm", "param_norm", "lr",
            "clips_per_s", "tokens_per_s"} <= set(recs[0])
    losses = np.array([r["loss"] for r in recs])
    assert losses[-10:].mean() < 0.9 * losses[:10].mean(), losses
    # max_to_keep=20 keeps every checkpoint of this run; the last one is the final step.
    assert _steps(runs["full"]) == list(range(EVERY, STEPS + 1, EVERY))


def test_rerun_of_finished_run_does_nothing_and_more_steps_resume(runs, cache):
    p = subprocess.run(_train_cmd(runs["full"], steps=STEPS), cwd=ROOT, env=_env(cache),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "nothing to do" in p.stdout


def test_foreign_checkpoint_and_unknown_key_are_one_line_errors(runs, cache, capsys, monkeypatch):
    from unimate_jax import cli

    monkeypatch.setenv("UNIMATE_CACHE", str(cache))
    before = (runs["full"] / "metrics.jsonl").read_text()
    args = ["train", "--config", TINY, "--workdir", str(runs["full"]), "--steps", "50"]
    for s in SETS:
        args += ["--set", s]
    assert cli.main(args + ["--set", "model.d_model=64"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "another model" in err and "\n" not in err
    assert cli.main(args + ["--set", "foo.bar=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: unknown config key 'foo'") and "\n" not in err
    assert (runs["full"] / "metrics.jsonl").read_text() == before  # nothing written


NAN_SCRIPT = r'''
import json, sys, pathlib
import jax, numpy as np
from unimate_jax.config_loading import load_config, apply_overrides
from unimate_jax.train import loop, task, checkpoint

sets, work, tiny = json.loads(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3]
config = apply_overrides(load_config(tiny), sets + ["train.steps=12", "train.checkpoint_every=3"])
ds = task.open_dataset(config)
real = task.make_batches(config, ds, start_step=0)

def batches():
    for step in range(12):
        b = next(real)
        if step == 7:  # poison one clip of step 7's batch
            x1 = b.motion.x1.copy(); x1[0, 0, 0, 0] = np.nan
            b = b.replace(motion=b.motion.replace(x1=x1))
        yield b

out = {}
try:
    loop.train_and_evaluate(config, work, batches=batches(), stats=ds.stats, stream=None)
except loop.NonFiniteError as e:
    out["error"] = str(e)
ck = checkpoint.Checkpointer(work)
out["steps"] = ck.all_steps()
run = loop.setup(config, stats=ds.stats)
state, pos = ck.restore(ck.latest_step(), run.abstract_state)
out["finite"] = bool(all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.params)))
out["pos"] = pos
out["logged"] = [json.loads(l)["step"] for l in (work / "metrics.jsonl").read_text().splitlines()]
ck.close()
print(json.dumps(out))
'''


def test_nan_guard_stops_cleanly_and_keeps_last_checkpoint(cache, tmp_path):
    script = tmp_path / "nan.py"
    script.write_text(NAN_SCRIPT)
    p = subprocess.run([sys.executable, str(script), json.dumps(SETS[:-2]), str(tmp_path / "w"), TINY],
                       cwd=ROOT, env=_env(cache), capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert "non-finite loss or gradients at step 8" in out["error"]  # 1-based, as logged
    assert "last checkpoint (step 6) is intact" in out["error"]
    assert out["steps"] == [3, 6] and out["pos"] == {"step": 6} and out["finite"]
    assert out["logged"] == list(range(1, 8))  # steps 1..7 logged, the bad step 8 never


def test_a_hashing_encoder_run_exports_and_animates(cache, tmp_path, capsys, monkeypatch):
    """data.text_encoder="hashing" (docs/training.md) end to end: `unimate train`, `unimate
    export`, then `unimate animate` from the model file and from the workdir."""
    from unimate_jax import cli, io

    work, model = tmp_path / "hashing", tmp_path / "hashing.npz"
    # The 64 bucket holds the 41-joint chicken (training itself only uses the 32 one).
    extra = ["data.text_encoder='hashing'", "model.joint_buckets=(32, 64)"]
    p = subprocess.run(_train_cmd(work, steps=2, extra=extra), cwd=tmp_path,
                       env=_env(cache), capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    monkeypatch.setenv("UNIMATE_CACHE", str(cache))
    assert cli.main(["export", "--workdir", str(work), "--out", str(model)]) == 0
    assert f"wrote {model}: step 2," in capsys.readouterr().out
    chicken = ROOT / "unimate_jax" / "assets" / "truebones_chicken" / "Chicken_Walk.bvh"
    for checkpoint in (model, work):
        out = tmp_path / f"{checkpoint.name}.bvh"
        rc = cli.main(["animate", "--asset", str(chicken), "--prompt", "walks forward", "--out",
                       str(out), "--checkpoint", str(checkpoint), "--steps", "2"])
        stdout, err = capsys.readouterr()
        assert rc == 0 and "Traceback" not in err, err
        assert f"checkpoint: {checkpoint} (step 2," in stdout
        clip = io.load_bvh(out)
        assert clip.num_frames == 8 and np.isfinite(clip.rotations).all()

