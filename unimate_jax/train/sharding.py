"""Device mesh, Linen logical-axis rules, and the shardings of the train state and batches.

One config runs anywhere: `mesh.shape` names a size per axis of ("data", "fsdp", "tensor") and
one entry may be -1 to take the remaining devices (MaxText style). Parameters carry logical axis
names (`nn.with_logical_partitioning` in the model); `mesh.rules` maps them to mesh axes. Batches
are split along their leading axis over ("data", "fsdp"): FSDP ranks are data-parallel ranks
whose weights are sharded too.
"""
from __future__ import annotations

import math
import os
from typing import Any, Sequence

import flax.linen as nn
import jax
import numpy as np
from jax.sharding import AxisType, NamedSharding, PartitionSpec as P

from unimate_jax.errors import UnimateError

MESH_AXES = ("data", "fsdp", "tensor")
BATCH_AXES = ("data", "fsdp")


class ShardingError(UnimateError):
    """A mesh that does not fit the devices, or a batch/param that does not divide the mesh."""


def resolve_mesh_shape(shape: Sequence[int], num_devices: int) -> tuple[int, ...]:
    """Replaces the (at most one) -1 entry so that the product equals `num_devices`."""
    shape = tuple(int(s) for s in shape)
    if len(shape) != len(MESH_AXES):
        raise ShardingError(f"mesh.shape must have {len(MESH_AXES)} entries {MESH_AXES}, got {shape}")
    if shape.count(-1) > 1 or any(s == 0 or s < -1 for s in shape):
        raise ShardingError(f"mesh.shape {shape}: sizes must be positive, with at most one -1")
    known = math.prod(s for s in shape if s != -1)
    if -1 in shape:
        if num_devices % known:
            raise ShardingError(
                f"mesh.shape {shape}: {num_devices} devices do not divide by the fixed axes ({known})")
        shape = tuple(num_devices // known if s == -1 else s for s in shape)
    if math.prod(shape) != num_devices:
        raise ShardingError(f"mesh.shape {shape} needs {math.prod(shape)} devices, found {num_devices}")
    return shape


def make_mesh(mesh_config, devices=None) -> jax.sharding.Mesh:
    """A ("data", "fsdp", "tensor") mesh over all (global) devices, `-1` resolved."""
    devices = list(devices if devices is not None else jax.devices())
    shape = resolve_mesh_shape(mesh_config.shape, len(devices))
    return jax.make_mesh(shape, MESH_AXES, axis_types=(AxisType.Auto,) * len(MESH_AXES),
                         devices=devices)


def logical_rules(mesh_config) -> tuple[tuple[str, Any], ...]:
    """`mesh.rules` as the tuple-of-pairs form Linen expects (lists from overrides become tuples)."""
    rules = []
    for name, axes in mesh_config.rules:
        if isinstance(axes, (list, tuple)):
            axes = tuple(axes)
        rules.append((str(name), axes))
    return tuple(rules)


def data_parallel_size(mesh) -> int:
    """Number of batch shards: the product of the mesh's "data" and "fsdp" sizes."""
    return math.prod(mesh.shape[a] for a in BATCH_AXES)


def check_global_batch(global_batch: int, mesh, process_count: int = 1) -> int:
    """Raises unless the global batch splits evenly over the data-parallel ranks and processes.

    Returns the per-process batch size.
    """
    dp = data_parallel_size(mesh)
    if global_batch < 1 or global_batch % dp:
        raise ShardingError(
            f"train.batch_size={global_batch} does not divide the data-parallel size {dp} "
            f"(mesh {dict(mesh.shape)}); use a multiple of {dp}")
    if global_batch % process_count:
        raise ShardingError(
            f"train.batch_size={global_batch} does not divide over {process_count} processes")
    return global_batch // process_count


def state_shardings(abstract_boxed_state, mesh, rules):
    """NamedShardings for every leaf of a state whose params still carry logical boxes.

    Leaves without logical names (step, rng, optimizer counters) are replicated.
    """
    specs = nn.get_partition_spec(abstract_boxed_state)
    return nn.logical_to_mesh_sharding(specs, mesh, rules)


def check_divisible(abstract_state, shardings) -> None:
    """Raises ShardingError naming the first leaf whose dims do not divide its mesh axes."""
    leaves = jax.tree_util.tree_flatten_with_path(abstract_state)[0]
    shard_leaves = jax.tree.leaves(shardings, is_leaf=lambda x: isinstance(x, NamedSharding))
    for (path, leaf), sharding in zip(leaves, shard_leaves):
        shape = getattr(leaf, "shape", ())
        for dim, axes in zip(shape, sharding.spec):
            if axes is None:
                continue
            axes = axes if isinstance(axes, tuple) else (axes,)
            size = math.prod(sharding.mesh.shape[a] for a in axes)
            if dim % size:
                raise ShardingError(
                    f"{jax.tree_util.keystr(path)} of shape {tuple(shape)} cannot be split over "
                    f"mesh axes {axes} (size {size}); change mesh.shape or mesh.rules")


def batch_sharding(mesh, ndim: int) -> NamedSharding:
    """Leading (batch) axis over ("data", "fsdp"), the rest replicated."""
    return NamedSharding(mesh, P(BATCH_AXES, *([None] * (ndim - 1))))


def batch_shardings(batch, mesh):
    """A tree of `batch_sharding` matching `batch` (numpy arrays or ShapeDtypeStructs)."""
    return jax.tree.map(lambda x: batch_sharding(mesh, np.ndim(x) if not hasattr(x, "ndim") else x.ndim),
                        batch)


def global_batch_from_local(local_batch, mesh, process_count: int | None = None):
    """Assembles global jax.Arrays from this process's slice of the batch (its rows)."""
    process_count = jax.process_count() if process_count is None else process_count

    def put(x):
        x = np.asarray(x)
        global_shape = (x.shape[0] * process_count,) + x.shape[1:]
        return jax.make_array_from_process_local_data(batch_sharding(mesh, x.ndim), x, global_shape)

    return jax.tree.map(put, local_batch)


def cluster_env_detected() -> bool:
    """True under a multi-task SLURM job or when a JAX coordinator address is exported."""
    try:
        ntasks = int(os.environ.get("SLURM_NTASKS", "1"))
    except ValueError:
        ntasks = 1
    return ntasks > 1 or bool(os.environ.get("JAX_COORDINATOR_ADDRESS"))


_INITIALIZED = False


def maybe_initialize_distributed(mesh_config) -> bool:
    """Calls `jax.distributed.initialize` once when asked for or when a cluster is detected.

    `mesh.coordinator_address`, `mesh.num_processes`, `mesh.process_id` (set by
    launch/local_multiprocess.py) are passed through; left empty, JAX reads SLURM / the
    JAX_COORDINATOR_ADDRESS environment itself. Must run before anything touches a device.
    """
    global _INITIALIZED
    explicit = bool(mesh_config.get("distributed", False))
    if _INITIALIZED or not (explicit or cluster_env_detected()):
        return _INITIALIZED
    kwargs = {}
    if mesh_config.get("coordinator_address"):
        kwargs["coordinator_address"] = mesh_config.coordinator_address
    if mesh_config.get("num_processes", 0):
        kwargs["num_processes"] = int(mesh_config.num_processes)
    if mesh_config.get("process_id", -1) >= 0 and kwargs:
        kwargs["process_id"] = int(mesh_config.process_id)
    jax.distributed.initialize(**kwargs)
    _INITIALIZED = True
    return True
