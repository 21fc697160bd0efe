"""Orbax checkpoints of the train state and the data-loader position, with a model fingerprint.

Layout: `<workdir>/checkpoints/<step>/{state,loader}` (Orbax, async, atomic: a save killed
half-way leaves only a temporary folder that is ignored) and `<workdir>/checkpoints/
fingerprint.json`, which records a hash of the parameter tree and of the model-config entries
that shape the parameters. A workdir whose fingerprint differs from the current model is refused
before any work starts, so a run never silently resumes (or overwrites) another model's
checkpoints; switching a compute-only setting (bf16, fused attention, joint buckets, clip
length) resumes.
"""
from __future__ import annotations

import json
import pathlib
from typing import Any

import jax
import orbax.checkpoint as ocp

from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_json, json_hash

FINGERPRINT = "fingerprint.json"

# Model-config keys that change how the model computes, not which parameters it has or what
# they mean, so a workdir resumes across them: compute dtype, attention kernel, the padding
# buckets of the joint axis and the clip length (positions enter through RoPE, no table).
# Every other key (widths, depths, switches, rope_base, ...) is part of the model identity.
COMPUTE_ONLY_KEYS = frozenset({"attention_impl", "dtype", "joint_buckets", "num_frames"})


class CheckpointError(UnimateError):
    """A checkpoint directory that cannot be resumed by this run."""


class ForeignCheckpointError(CheckpointError):
    """The workdir holds checkpoints of a different model (param tree or model config)."""


def _json_model(model_config) -> dict:
    """The model section as plain JSON values (tuples -> lists), as fingerprint.json stores it."""
    model = model_config.to_dict() if hasattr(model_config, "to_dict") else dict(model_config)
    return json.loads(json.dumps(model, default=str))


def shape_config(model_config) -> dict:
    """The model-config entries that shape the parameters: all but COMPUTE_ONLY_KEYS."""
    return {k: v for k, v in _json_model(model_config).items() if k not in COMPUTE_ONLY_KEYS}


def fingerprint(model_config, abstract_params) -> dict:
    """Hashes of the parameter-shaping model config and of the param tree (paths, shapes, dtypes).

    `abstract_params` may be ShapeDtypeStructs or arrays (only shapes and dtypes are read).
    """
    leaves = jax.tree_util.tree_flatten_with_path(abstract_params)[0]
    tree = [[jax.tree_util.keystr(p), list(x.shape), str(x.dtype)] for p, x in leaves]
    model = _json_model(model_config)
    return {
        "shape_config_hash": json_hash(shape_config(model)),
        "param_tree_hash": json_hash(tree),
        "param_count": int(sum(int(x.size) for _, x in leaves)),
        "model_config": model,
    }


def _stored_shape_hash(found: dict) -> str | None:
    """The shape-config hash of a stored fingerprint, also for the older format.

    Fingerprints written before `shape_config_hash` existed hold `config_hash` (over the whole
    model config, compute-only keys included: not compared, else bf16 could never resume) and
    `model_config`, from which the shape hash is recomputed.
    """
    if found.get("shape_config_hash"):
        return found["shape_config_hash"]
    if isinstance(found.get("model_config"), dict):
        return json_hash(shape_config(found["model_config"]))
    return None


def _differing_keys(found: dict, expected: dict) -> str:
    old, new = found.get("model_config"), expected.get("model_config")
    if not isinstance(old, dict) or not isinstance(new, dict):
        return ""
    keys = sorted(k for k in set(old) | set(new)
                  if k not in COMPUTE_ONLY_KEYS and old.get(k) != new.get(k))
    return f": {', '.join(f'{k} {old.get(k)!r} -> {new.get(k)!r}' for k in keys)}" if keys else ""


class Checkpointer:
    """Async Orbax `CheckpointManager` for (TrainState, loader position) pairs."""

    def __init__(self, workdir, *, max_to_keep: int = 3, async_save: bool = True):
        self.directory = pathlib.Path(workdir).absolute() / "checkpoints"
        options = ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep, create=True, enable_async_checkpointing=async_save)
        self.manager = ocp.CheckpointManager(self.directory, options=options,
                                             item_names=("state", "loader"))

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def all_steps(self) -> list[int]:
        return list(self.manager.all_steps())

    def check_fingerprint(self, expected: dict) -> None:
        """Writes the fingerprint on first use; raises ForeignCheckpointError on a mismatch."""
        path = self.directory / FINGERPRINT
        has_ckpt = self.latest_step() is not None
        if path.exists():
            found = json.loads(path.read_text())
            if found.get("param_tree_hash") != expected["param_tree_hash"]:
                raise ForeignCheckpointError(
                    f"{self.directory} holds checkpoints of another model (parameter tree hash "
                    f"{found.get('param_tree_hash')} != {expected['param_tree_hash']}"
                    f"{_differing_keys(found, expected)}); use a new --workdir")
            stored = _stored_shape_hash(found)
            if stored is not None and stored != expected["shape_config_hash"]:
                raise ForeignCheckpointError(
                    f"{self.directory} holds checkpoints of another model (model config hash "
                    f"{stored} != {expected['shape_config_hash']}"
                    f"{_differing_keys(found, expected)}); use a new --workdir")
        elif has_ckpt:
            raise ForeignCheckpointError(
                f"{self.directory} holds checkpoints without {FINGERPRINT}; not written by this "
                "trainer, use a new --workdir")
        elif jax.process_index() == 0:
            atomic_write_json(path, expected)

    def save(self, step: int, state, loader_state: dict, *, force: bool = False) -> bool:
        """Starts an async save of `state` and the JSON `loader_state` at `step`."""
        return self.manager.save(
            int(step), args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                               loader=ocp.args.JsonSave(dict(loader_state))),
            force=force)

    def restore(self, step: int, abstract_state) -> tuple[Any, dict]:
        """Restores `step` into the shapes/dtypes/shardings of `abstract_state`."""
        try:
            restored = self.manager.restore(
                int(step), args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract_state),
                                                   loader=ocp.args.JsonRestore()))
        except (ValueError, KeyError, TypeError) as e:
            raise CheckpointError(f"cannot restore {self.directory}/{step}: {e}") from e
        return restored["state"], dict(restored["loader"])

    def wait(self) -> None:
        self.manager.wait_until_finished()

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()
