"""The paper family's training task: binds TADiT, the flow loss and the data pipeline to the
one trainer (`train.loop.train`; the released family's task is `train.official.ReleasedTask`).

The trainer (`state`, `step`, `sharding`, `checkpoint`, `loop`) only sees the task's calls
(`loop`'s docstring): `PaperTask` builds them from a config. The data pipeline is `ShardedDataset(data.dir)` ->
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
from unimate_jax.data.batch import validate
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_text, json_hash
from unimate_jax.model.config import validate_model_config
from unimate_jax.model.tadit import TADiT, example_inputs
from unimate_jax.text.source import text_interface
from unimate_jax.train.errors import TrainingError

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


def shape_and_tokens(batch) -> tuple[tuple, int]:
    """The motion shape (B, T, J, 12) and the padded token count of a `Batch`."""
    return tuple(batch.motion.x1.shape), tokens_in(batch)


def check_config(config) -> None:
    """The paper family's config checks (sections, train counts, the model section)."""
    for section in ("model", "flow", "train", "data", "mesh"):
        if section not in config:
            raise TrainingError(f"config has no {section!r} section; expected a config built "
                                "with unimate_jax.train.config.add_sections")
    t = config.train
    if t.steps < 1:
        raise TrainingError(f"train.steps must be >= 1, got {t.steps}")
    if t.log_every < 1 or t.checkpoint_every < 1:
        raise TrainingError("train.log_every and train.checkpoint_every must be >= 1")
    # Variants validate the model section, but --set / code can still make it impossible
    # (num_heads that do not divide d_model, attention_impl="foo"): one line, not a Flax crash.
    validate_model_config(config.model)


class PaperTask:
    """The paper family's task for `loop.train`: the zoo / motion files / shards of
    `config.data` through `make_batches` (or given `batches` with their `stats`), the flow
    loss, a fresh TADiT init; `config.json` + `stats.json` beside the checkpoints."""

    check = staticmethod(validate)
    shape_and_tokens = staticmethod(shape_and_tokens)

    def __init__(self, config, *, batches: Iterator | None = None, stats=None):
        self.config, self._batches, self.stats = config, batches, stats
        self.dataset = self.text = None

    def check_config(self) -> None:
        check_config(self.config)
        if (self._batches is not None and self.stats is None
                and float(self.config.flow.lambda_geo) > 0):
            raise TrainingError("train_and_evaluate(batches=...) needs stats= (the statistics the "
                                "batches were normalised with): the geodesic loss must not run on "
                                "normalised 6-D channels; or set flow.lambda_geo=0")

    def prepare(self, pid: int, nproc: int) -> None:
        if self._batches is not None:
            return
        self.text = text_interface(self.config)        # the width check first
        self.dataset = open_dataset(self.config)
        self.stats = self.dataset.stats
        if self.stats is None:
            raise TrainingError(f"dataset {self.config.data.dir or 'zoo'} has no feature statistics")

    @property
    def loss_fn(self):
        return model_and_loss(self.config)[2](self.stats)

    def initial_state(self, run, rng):
        return run.init_state(rng)

    def batches(self, start: int, loader_pos: dict, pid: int, nproc: int):
        if self._batches is not None:
            return self._batches
        return make_batches(self.config, self.dataset, start_step=int(loader_pos["step"]),
                            process_index=pid, process_count=nproc, text=self.text)

    def write_run_files(self, workdir) -> None:
        """`config.json` + `stats.json` beside the checkpoints, so a workdir is a complete model
        (`unimate export`, `train.export.from_workdir`) without the config file or the data."""
        if self.dataset is None:
            return
        workdir = pathlib.Path(workdir)
        workdir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(workdir / "config.json",
                          self.config.to_json_best_effort(indent=1, sort_keys=True) + "\n")
        self.dataset.stats.save(workdir / "stats.json")

    def describe(self, start: int):
        return None
