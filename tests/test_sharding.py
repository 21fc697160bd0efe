"""Mesh construction, batch divisibility, and 1 vs 8 (fake) devices vs 2 processes giving one loss."""
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from unimate_jax.errors import ConfigError
from unimate_jax.train import config as train_config
from unimate_jax.train import sharding

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_resolve_mesh_shape():
    assert sharding.resolve_mesh_shape((-1, 1, 1), 8) == (8, 1, 1)
    assert sharding.resolve_mesh_shape((2, -1, 1), 8) == (2, 4, 1)
    assert sharding.resolve_mesh_shape((1, 1, 1), 1) == (1, 1, 1)
    with pytest.raises(sharding.ShardingError, match="at most one -1"):
        sharding.resolve_mesh_shape((-1, -1, 1), 8)
    with pytest.raises(sharding.ShardingError, match="needs 4 devices, found 8"):
        sharding.resolve_mesh_shape((2, 2, 1), 8)
    with pytest.raises(sharding.ShardingError, match="do not divide"):
        sharding.resolve_mesh_shape((-1, 3, 1), 8)


def test_variant_tokens_set_mesh_and_batch():
    from unimate_jax.model import config as model_config

    c = train_config.add_sections(model_config.base_config())
    model_config.apply_variants(c, "dp_fsdp=4,batch=64,train_steps=7", train_config.TRAIN_VARIANTS)
    assert (tuple(c.mesh.shape), c.train.batch_size, c.train.steps) == ((-1, 4, 1), 64, 7)
    model_config.apply_variants(c, "mesh=2x2x2", train_config.TRAIN_VARIANTS)
    assert tuple(c.mesh.shape) == (2, 2, 2)
    with pytest.raises(ConfigError, match="mesh=DxFxT"):
        model_config.apply_variants(c, "mesh=2x2", train_config.TRAIN_VARIANTS)


def test_indivisible_global_batch_is_a_clear_error():
    import jax

    class FakeMesh:  # only .shape is read: the check must not need the devices
        shape = {"data": 4, "fsdp": 2, "tensor": 1}

    assert sharding.check_global_batch(16, FakeMesh()) == 16
    assert sharding.check_global_batch(16, FakeMesh(), process_count=2) == 8
    with pytest.raises(sharding.ShardingError, match=r"batch_size=12 does not divide the data-parallel size 8"):
        sharding.check_global_batch(12, FakeMesh())
    assert jax.device_count() == 1  # the suite itself stays on one device


def test_logical_rules_give_fsdp_and_tensor_param_specs():
    import flax.linen as nn
    from jax.sharding import PartitionSpec as P

    rules = sharding.logical_rules(train_config.mesh_config())
    assert nn.logical_to_mesh_axes(("embed", "mlp"), rules) == P("fsdp", "tensor")
    # Activations: batch takes data+fsdp first, so embed is left unsharded (no axis used twice).
    assert nn.logical_to_mesh_axes(("batch", "frames", "joints", "embed"), rules) == \
        P(("data", "fsdp"), None, None, None)


# ----------------------------------------------------------------------------- multi-device runs
# Small data (4 zoo families of at most 32 joints x 2 clips) and one joint bucket keep each run
# at one compile.
SETS = ["data.zoo_families=('biped','snake','quadruped','fish')", "data.zoo_clips_per_family=2",
        "model.joint_buckets=(32,)", "model.num_blocks=1", "train.batch_size=8", "train.log_every=1"]

EIGHT_DEVICES = r'''
import json, sys, pathlib, time
t0 = time.time()
import jax, numpy as np
from unimate_jax.config_loading import load_config, apply_overrides
from unimate_jax.train import loop, task, sharding as shd

sets, out = json.loads(sys.argv[1]), pathlib.Path(sys.argv[2])
assert jax.device_count() == 8
config = apply_overrides(load_config("configs/tiny.py"), sets)
config.train.compilation_cache = False
ds = task.open_dataset(config)
text = task.text_interface(config)
result = {}
for name, shape, devices in [("one", (1, 1, 1), jax.devices()[:1]), ("data8", (-1, 1, 1), None),
                             ("data2_fsdp4", (2, 4, 1), None)]:
    config.mesh.shape = shape
    run = loop.setup(config, shd.make_mesh(config.mesh, devices), stats=ds.stats, process_count=1)
    batches = task.make_batches(config, ds, start_step=0, text=text)
    losses = []
    with jax.set_mesh(run.mesh):
        state = run.init_state(jax.random.key(0))
        fn = None
        for _ in range(2):
            batch = shd.global_batch_from_local(next(batches), run.mesh, 1)
            fn = fn or run.step_fn(batch)
            state, m = fn(state, batch)
            losses.append(float(m["loss"]))
        leaves = jax.tree_util.tree_flatten_with_path(state.params)[0]
        w1 = next(x for p, x in leaves if "'w1'" in jax.tree_util.keystr(p))
        spec = w1.sharding.spec
    result[name] = {"losses": losses, "spec": str(spec), "t": time.time() - t0}
# An indivisible global batch fails before any work (no checkpoint, no metrics).
config.mesh.shape = (-1, 1, 1)
config.train.batch_size = 12
work = out.parent / "indivisible"
try:
    loop.train_and_evaluate(config, work)
except shd.ShardingError as e:
    result["indivisible"] = str(e)
result["indivisible_wrote"] = sorted(p.name for p in work.glob("*")) if work.exists() else []
out.write_text(json.dumps(result))
'''


def _env(cache: pathlib.Path, devices: int = 1) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu", UNIMATE_CACHE=str(cache),
               # Optimisation level 0 compiles ~3x faster; every run compared here uses it.
               XLA_FLAGS=f"--xla_force_host_platform_device_count={devices} "
                         "--xla_backend_optimization_level=0")
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    return env


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.getbasetemp() / "unimate-train-cache"


@pytest.fixture(scope="module")
def eight_device_result(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("eight") / "result.json"
    script = out.parent / "eight.py"
    script.write_text(EIGHT_DEVICES)
    proc = subprocess.run([sys.executable, str(script), json.dumps(SETS), str(out)], cwd=ROOT,
                          env=_env(cache, 8), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


def test_one_vs_eight_devices_same_loss(eight_device_result):
    r = eight_device_result
    one = np.array(r["one"]["losses"])
    for name in ("data8", "data2_fsdp4"):
        np.testing.assert_allclose(np.array(r[name]["losses"]), one, rtol=2e-5, atol=1e-6, err_msg=name)
    assert one[1] != one[0]  # the second loss comes after a real update
    # FSDP really shards the weights: SwiGLU w1 (embed, mlp) -> ("fsdp", "tensor").
    assert "fsdp" in r["data2_fsdp4"]["spec"]


def test_indivisible_batch_on_eight_devices_fails_before_work(eight_device_result):
    r = eight_device_result
    assert "batch_size=12 does not divide the data-parallel size 8" in r["indivisible"]
    assert r["indivisible_wrote"] == []


def test_two_processes_same_loss(eight_device_result, cache, tmp_path):
    work = tmp_path / "mp"
    args = [sys.executable, str(ROOT / "launch" / "local_multiprocess.py"), "--num-processes", "2",
            "--", "--config", "configs/tiny.py", "--workdir", str(work), "--steps", "2",
            "--set", "train.compilation_cache=False"]
    for s in SETS:
        args += ["--set", s]
    proc = subprocess.run(args, cwd=ROOT, env=_env(cache, 1), capture_output=True, text=True,
                          timeout=600)
    log1 = (work / "process_1.log").read_text() if (work / "process_1.log").exists() else ""
    assert proc.returncode == 0, proc.stderr[-3000:] + log1[-2000:]
    records = [json.loads(l) for l in (work / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in records] == [1, 2]
    np.testing.assert_allclose([r["loss"] for r in records], eight_device_result["one"]["losses"],
                               rtol=2e-5, atol=1e-6)
