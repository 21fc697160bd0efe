"""The single-file model: EMA params + feature statistics + config + fingerprint in one `.npz`.

This is what ships inside the package (`unimate_jax/assets/default_model.npz`) and what
`unimate export` writes from an Orbax training workdir. It loads with numpy alone (no Orbax, no
pickle: `np.load(allow_pickle=False)`), so a pip-installed package animates with no download.

Layout of the npz:
  `params/<a>/<b>/...`  float32 arrays, one per leaf of the Flax param tree (EMA weights);
  `meta`                uint8 bytes of a JSON object: format, config (the full ConfigDict),
                        stats (`motion.FeatureStats.to_dict()`), fingerprint (`model.fingerprint.fingerprint`:
                        the param-tree hash and the shape-config hash), step, source.
"""
from __future__ import annotations

import dataclasses
import io as _io
import json
import pathlib
from typing import Any

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_bytes

FORMAT = "unimate-model/1"
DEFAULT_MODEL = pathlib.Path(__file__).resolve().parent / "assets" / "default_model.npz"


class ModelFileError(UnimateError):
    """A model file or workdir that cannot be loaded (missing, foreign, corrupt, incomplete)."""


@dataclasses.dataclass(frozen=True)
class ModelFile:
    """A loaded model: nested dict of float32 numpy params, stats, config and metadata."""

    params: dict
    stats: Any                   # motion.FeatureStats
    config: Any                  # ml_collections.ConfigDict (model, flow, sampling, data, ...)
    fingerprint: dict
    step: int
    source: str                  # where it came from (file path or workdir)

    @property
    def param_count(self) -> int:
        return int(sum(np.size(x) for x in _leaves(self.params)))


def _leaves(tree):
    for v in tree.values():
        if isinstance(v, dict):
            yield from _leaves(v)
        else:
            yield v


def _flatten(tree: dict, prefix: str = "params") -> dict[str, np.ndarray]:
    out = {}
    for k, v in tree.items():
        if "/" in k:
            raise ModelFileError(f"param name {k!r} contains '/'")
        key = f"{prefix}/{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = np.asarray(v, np.float32)
    return out


def _unflatten(flat: dict[str, np.ndarray]) -> dict:
    tree: dict = {}
    for key, value in flat.items():
        node = tree
        *parents, leaf = key.split("/")[1:]
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return tree


def save(path, params, stats, config, fingerprint: dict, *, step: int, source: str) -> None:
    """Writes the model file atomically. `params` is any pytree of dicts (jax or numpy leaves)."""
    import jax

    params = jax.tree.map(lambda x: np.asarray(x, np.float32), jax.device_get(params))
    meta = {"format": FORMAT, "config": json.loads(config.to_json_best_effort()),
            "stats": stats.to_dict(), "fingerprint": fingerprint, "step": int(step),
            "source": str(source)}
    arrays = _flatten(dict(params))
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)
    buf = _io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load(path=None) -> ModelFile:
    """Reads a model file (default: the bundled one); checks format, stats and the fingerprint."""
    import ml_collections

    from unimate_jax.motion import FeatureStats

    path = pathlib.Path(path) if path is not None else DEFAULT_MODEL
    if not path.is_file():
        if path == DEFAULT_MODEL:
            raise ModelFileError(
                f"the bundled default model {path} is missing from this installation; reinstall "
                "unimate-jax from a source tree that has it, or pass --checkpoint DIR|FILE")
        raise ModelFileError(f"model file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            flat = {k: z[k] for k in z.files}
        meta = json.loads(bytes(flat.pop("meta")).decode())
    except (OSError, ValueError, KeyError, UnicodeDecodeError) as e:
        raise ModelFileError(f"{path} is not a unimate model file ({type(e).__name__}: {e})") from None
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{path}: unknown model file format {meta.get('format')!r}, expected {FORMAT}")
    params = _unflatten(flat)
    config = ml_collections.ConfigDict(meta["config"])
    _fix_tuples(config)
    fp = meta["fingerprint"]
    check_fingerprint(config, params, fp, str(path))
    stats = FeatureStats.from_dict(meta["stats"], source=f"{path} stats")
    return ModelFile(params, stats, config, fp, int(meta.get("step", 0)), str(path))


def _fix_tuples(config) -> None:
    """JSON turns tuples into lists; the configs use tuples (joint buckets, mesh shape, ...)."""
    for key, value in config.items():
        if hasattr(value, "items"):
            _fix_tuples(value)
        elif isinstance(value, list):
            config[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)


def check_fingerprint(config, params, fingerprint: dict, source: str) -> None:
    """The param tree must be the one the config builds (catches a foreign or edited file)."""
    import flax.linen as nn
    import jax

    from unimate_jax.model.fingerprint import fingerprint as make_fingerprint
    from unimate_jax.train.task import model_and_loss

    _, init_params, _ = model_and_loss(config)
    abstract = jax.eval_shape(lambda k: nn.unbox(init_params(k)), jax.random.key(0))
    expected = make_fingerprint(config.model, abstract)
    found = make_fingerprint(config.model, jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype), params))
    if found["param_tree_hash"] != expected["param_tree_hash"]:
        raise ModelFileError(f"{source}: its parameters do not match its model config "
                             "(foreign or damaged model file)")
    if fingerprint.get("param_tree_hash") != expected["param_tree_hash"]:
        raise ModelFileError(f"{source}: fingerprint {fingerprint.get('param_tree_hash')} does not "
                             f"match the model it holds ({expected['param_tree_hash']})")


def from_workdir(workdir, config=None, step: int | None = None) -> ModelFile:
    """EMA params of an Orbax training workdir (latest step unless `step`), as a ModelFile.

    The config and the feature statistics are those the run saved in `<workdir>/config.json`
    and `<workdir>/stats.json`; `config` overrides the saved config (e.g. for workdirs written
    before the trainer saved it).
    """
    import jax
    import ml_collections

    from unimate_jax.motion import FeatureStats
    from unimate_jax.train import loop
    from unimate_jax.model.fingerprint import fingerprint
    from unimate_jax.train.checkpoint import Checkpointer

    workdir = pathlib.Path(workdir)
    if not (workdir / "checkpoints").is_dir():
        raise ModelFileError(f"{workdir} is not a training workdir (no checkpoints/ folder); pass "
                             "a workdir of `unimate train` or a model file (.npz)")
    if config is None:
        if not (workdir / "config.json").is_file():
            raise ModelFileError(f"{workdir}/config.json is missing; pass --config the run used")
        config = ml_collections.ConfigDict(json.loads((workdir / "config.json").read_text()))
        _fix_tuples(config)
    if not (workdir / "stats.json").is_file():
        raise ModelFileError(f"{workdir}/stats.json (the run's feature statistics) is missing")
    stats = FeatureStats.load(workdir / "stats.json")
    run = loop.setup(config, stats=stats, process_count=1)
    ckpt = Checkpointer(workdir, async_save=False)
    try:
        fp = fingerprint(config.model, run.abstract_state.params)
        ckpt.check_fingerprint(fp)
        step = ckpt.latest_step() if step is None else int(step)
        if step is None:
            raise ModelFileError(f"{workdir} has no checkpoint yet")
        with jax.set_mesh(run.mesh):
            state, _ = ckpt.restore(step, run.abstract_state)
        params = jax.tree.map(np.asarray, jax.device_get(state.ema_params))
    finally:
        ckpt.close()
    return ModelFile(params, stats, config, fp, int(step), str(workdir))


def resolve(checkpoint=None) -> ModelFile:
    """None -> the bundled model; a directory -> an Orbax workdir (EMA); a file -> a model file."""
    if checkpoint is None:
        return load()
    path = pathlib.Path(checkpoint).expanduser()
    if path.is_dir():
        return from_workdir(path)
    return load(path)


def main(argv=None) -> int:
    """`unimate export --workdir W --out FILE.npz [--config C] [--step N]`."""
    import argparse
    import time

    p = argparse.ArgumentParser(prog="unimate export", description=(
        "Write the EMA params, feature statistics and config of a training workdir as one "
        "model file that loads without Orbax (what the package bundles)."))
    p.add_argument("--workdir", required=True)
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--config", help="configs/X.py[:variant] when the workdir has no config.json")
    p.add_argument("--step", type=int, help="checkpoint step (default: the latest)")
    args = p.parse_args(argv)
    if not args.out.endswith(".npz"):
        raise ModelFileError(f"--out {args.out!r}: model files end in .npz")
    config = None
    if args.config:
        from unimate_jax.config_loading import load_config
        config = load_config(args.config)
    t0 = time.perf_counter()
    mf = from_workdir(args.workdir, config, args.step)
    save(args.out, mf.params, mf.stats, mf.config, mf.fingerprint, step=mf.step,
         source=f"{pathlib.Path(args.workdir).name} step {mf.step}")
    size = pathlib.Path(args.out).stat().st_size
    print(f"wrote {args.out}: step {mf.step}, {mf.param_count:,} params, {size / 1e6:.1f} MB "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0
