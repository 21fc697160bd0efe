"""A training workdir as a model file: the EMA params of its latest (or a chosen) checkpoint,
with the config and feature statistics the run saved beside it (`unimate export` writes it).

`resolve` is the one place that opens every kind of checkpoint a user can name: None (the
bundled model), a model file, or a training workdir.
"""
from __future__ import annotations

import json
import pathlib

import jax
import ml_collections
import numpy as np

from unimate_jax.config_loading import fix_tuples
from unimate_jax.inference import model_file
from unimate_jax.inference.bundled import convert_first
from unimate_jax.inference.model_file import ModelFile, ModelFileError
from unimate_jax.model.fingerprint import fingerprint
from unimate_jax.motion import FeatureStats
from unimate_jax.train import loop
from unimate_jax.train.checkpoint import Checkpointer


def from_workdir(workdir, step: int | None = None) -> ModelFile:
    """EMA params of an Orbax training workdir (latest step unless `step`), as a ModelFile.

    The config and the feature statistics are those the run saved in `<workdir>/config.json`
    and `<workdir>/stats.json`.
    """
    workdir = pathlib.Path(workdir)
    if not (workdir / "checkpoints").is_dir():
        raise ModelFileError(f"{workdir} is not a training workdir (no checkpoints/ folder); pass "
                             "a workdir of `unimate train` or a model file (.npz)")
    if not (workdir / "config.json").is_file():
        raise ModelFileError(f"{workdir}/config.json (the run's config) is missing")
    config = ml_collections.ConfigDict(json.loads((workdir / "config.json").read_text()))
    fix_tuples(config)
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
    """None -> the bundled model; a directory -> an Orbax workdir (EMA); a file -> a model file.
    An official experiment folder is refused with its `unimate convert` line."""
    official = isinstance(checkpoint, (str, pathlib.Path)) and convert_first(checkpoint)
    if official:
        raise ModelFileError(official)
    if checkpoint is not None and pathlib.Path(checkpoint).expanduser().is_dir():
        return from_workdir(pathlib.Path(checkpoint).expanduser())
    return model_file.resolve(checkpoint)
