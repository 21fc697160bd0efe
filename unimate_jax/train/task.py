"""The UniMate training task: binds TADiT, the flow loss and the data pipeline to the trainer.

The trainer (`state`, `step`, `sharding`, `checkpoint`, `loop`) only sees `init_params(key)`,
`loss_fn(params, batch, rng) -> (loss, terms)` and an iterator of host batches; this module
builds those three from a config. The data pipeline is `ShardedDataset(data.dir)` ->
`make_loader`; with an empty `data.dir` a procedural zoo is generated, curated into shards and
cached (see `zoo_dataset_dir`).
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import pathlib
import sys
from typing import Any, Iterator

from unimate_jax import flow
from unimate_jax.caches import cache_root
from unimate_jax.data import curation, loader, zoo
from unimate_jax.data.shards import ShardedDataset
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import json_hash
from unimate_jax.model.tadit import TADiT, example_inputs
from unimate_jax.text.source import text_interface

ASSETS = pathlib.Path(__file__).resolve().parents[1] / "assets"


class DataSetupError(UnimateError):
    """The training data cannot be prepared (missing shards, text widths that do not match)."""


def model_and_loss(config):
    """(model, init_params(key) -> boxed params, loss_fn(params, batch, rng) -> (loss, terms)).

    `terms` are named `loss_mse`, `loss_geo`, `loss_smooth` in the metrics. `stats` (dataset
    feature statistics for the geodesic term) are bound later by `bind_stats`.
    """
    model = TADiT(config.model)
    example = example_inputs(config.model, batch=1, frames=2)

    def init_params(key):
        return model.init(key, *example)["params"]

    def make_loss(stats=None):
        def loss_fn(params, batch, rng):
            loss, terms = flow.loss_fn(params, model.apply, batch, rng, config, stats)
            return loss, {f"loss_{k}": v for k, v in terms.items() if k != "total"}
        return loss_fn

    return model, init_params, make_loss


def real_clip_dirs(config) -> list[pathlib.Path]:
    """`data.real_dirs` as paths; "assets:NAME" is a folder bundled in `unimate_jax/assets`."""
    out = []
    for entry in config.data.get("real_dirs", ()):
        entry = str(entry)
        path = (ASSETS / entry[len("assets:"):] if entry.startswith("assets:")
                else pathlib.Path(entry).expanduser())
        if not path.is_dir():
            raise DataSetupError(f"data.real_dirs entry {entry!r}: {path} is not a folder")
        out.append(path)
    return out


def _zoo_key(config) -> str:
    d = config.data
    spec = {"families": list(d.zoo_families), "clips_per_family": int(d.zoo_clips_per_family),
            "frames": int(d.zoo_frames), "seed": int(d.zoo_seed),
            # format 2: planted-foot gait and leg-named quadruped front feet (zoo/gait.py);
            # caches of the sliding format-1 gait are not reused.
            "format": 2}
    # Keys added later enter the hash only when set, so existing caches keep their names.
    if int(d.get("zoo_skeletons_per_family", 2)) != 2:
        spec["skeletons_per_family"] = int(d.zoo_skeletons_per_family)
    if d.get("zoo_name_styles"):
        spec["name_styles"] = list(d.zoo_name_styles)
    real = real_clip_dirs(config)
    if real:  # the content of the real clips, not just their folder names
        h = hashlib.sha256()
        for folder in real:
            for f in sorted(folder.rglob("*")):
                if f.is_file():
                    h.update(f.relative_to(folder).as_posix().encode() + f.read_bytes())
        spec["real"] = h.hexdigest()[:16]
    return json_hash(spec, 12)  # 12 hex digits: the cache folders already on disk keep their names


@contextlib.contextmanager
def _file_lock(path: pathlib.Path):
    """Exclusive lock so that concurrent runs (several processes, parallel tests) build once."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def zoo_dataset_dir(config) -> pathlib.Path:
    """Shards of the procedural zoo for `config.data.zoo_*` (+ `data.real_dirs`), built once.

    Layout: `<cache>/zoo-<hash>/bvh/` (make_zoo output) and `<cache>/zoo-<hash>/shards/`
    (curation output; complete when its manifest.json exists).
    """
    d = config.data
    root = cache_root(config) / f"zoo-{_zoo_key(config)}"
    shards = root / "shards"
    if (shards / "manifest.json").exists():
        return shards
    with _file_lock(root.with_suffix(".lock")):
        if not (shards / "manifest.json").exists():
            print(f"no --data given: building the procedural zoo dataset in {root} (once, cached)",
                  file=sys.stderr, flush=True)
            zoo.make_zoo(root / "bvh", families=tuple(d.zoo_families) or None,
                         clips_per_family=int(d.zoo_clips_per_family), frames=int(d.zoo_frames),
                         seed=int(d.zoo_seed),
                         skeletons_per_family=int(d.get("zoo_skeletons_per_family", 2)),
                         name_styles=tuple(d.get("zoo_name_styles", ())) or None,
                         progress=True)
            # Feature statistics are computed over exactly these training clips: held-out
            # families are simply not generated, so no evaluation clip enters them.
            curation.preprocess([root / "bvh", *real_clip_dirs(config)], shards,
                                curation.default_config(), progress=True)
    return shards


def loader_config(config):
    """The loader's ConfigDict: `config.data`'s loader keys + batch/joint/descriptor sizes."""
    mc = config.model
    lc = loader.default_config(global_batch_size=int(config.train.batch_size), joint_buckets=mc.joint_buckets,
                               m=mc.m, max_hops=mc.max_hops, max_depth=mc.max_depth)
    for key in loader.settings_config().keys():
        if key in config.data:
            lc[key] = config.data[key]
    if "augment" in lc and "m" in lc.augment:
        lc.augment.m = config.model.m
    return lc


def open_dataset(config):
    """`ShardedDataset` of `data.dir`, or of the cached zoo when `data.dir` is empty."""
    path = pathlib.Path(config.data.dir).expanduser() if config.data.dir else zoo_dataset_dir(config)
    if not path.exists():
        raise DataSetupError(f"data.dir {str(path)!r} does not exist; run `unimate preprocess` first")
    return ShardedDataset(path)


def make_batches(config, dataset, *, start_step: int, process_index: int = 0,
                 process_count: int = 1, text=None) -> Iterator[Any]:
    """This process's host batches from `start_step` on (the batch at step k is fixed by seed, k)."""
    return iter(loader.make_loader(dataset, loader_config(config), seed=int(config.train.seed),
                            process_index=process_index, process_count=process_count,
                            text_cache=text if text is not None else text_interface(config),
                            start_step=start_step))


def tokens_in(batch) -> int:
    """Padded tokens the model processes: B x (T + 1) x J (the skeleton row is prepended)."""
    b, t, j = batch.motion.x1.shape[:3]
    return int(b * (t + 1) * j)
