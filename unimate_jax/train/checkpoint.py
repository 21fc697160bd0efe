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
from unimate_jax.fileio import atomic_write_json
from unimate_jax.model.fingerprint import differing_keys

FINGERPRINT = "fingerprint.json"


class CheckpointError(UnimateError):
    """A checkpoint directory that cannot be resumed by this run."""


class ForeignCheckpointError(CheckpointError):
    """The workdir holds checkpoints of a different model (param tree or model config)."""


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
                    f"{differing_keys(found, expected)}); use a new --workdir")
            stored = found.get("shape_config_hash")
            if stored is None:
                raise ForeignCheckpointError(
                    f"{self.directory}/{FINGERPRINT} has no shape_config_hash; not written by "
                    "this trainer, use a new --workdir")
            if stored != expected["shape_config_hash"]:
                raise ForeignCheckpointError(
                    f"{self.directory} holds checkpoints of another model (model config hash "
                    f"{stored} != {expected['shape_config_hash']}"
                    f"{differing_keys(found, expected)}); use a new --workdir")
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
