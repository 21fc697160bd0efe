"""Toy inputs for tests, notebooks and benchmarks: random trees -> padded model inputs (numpy)."""
from __future__ import annotations

from typing import Sequence

import jax
import numpy as np

from unimate_jax.data.batch import SkeletonBatch, build_skeleton_batch
from unimate_jax.model.options import option
from unimate_jax.skeleton import Descriptors, Skeleton


def toy_descriptors(parents: Sequence[int], m: int = 8, seed: int = 0) -> Descriptors:
    """Descriptors of a BFS-ordered tree with random offsets (names "j0", "j1", ...)."""
    rng = np.random.default_rng(seed)
    parents = np.asarray(parents)
    skel = Skeleton(parents, rng.normal(size=(len(parents), 3)) * 0.2, [f"j{i}" for i in range(len(parents))])
    vecs, vals = skel.laplacian_eigenvectors(m)
    rest = skel.rest_positions
    return Descriptors(parents=skel.parents, rest_positions=rest.astype(np.float32),
                       parent_rest_positions=rest[skel.parents].astype(np.float32),
                       relations=skel.relations(), hops=skel.hop_distances(), depths=skel.depths,
                       standard_names=skel.names, name_indices=np.zeros(len(parents), np.int32),
                       eigvecs=vecs, eigvals=vals, diameter=skel.diameter())


def random_parents(num_joints: int, seed: int = 0) -> list[int]:
    """A random tree in BFS order (parents[j] < j, and non-decreasing so BFS holds)."""
    rng = np.random.default_rng(seed)
    parents = [0]
    for j in range(1, num_joints):
        parents.append(int(rng.integers(parents[-1] if j > 1 else 0, j)))
    return parents


def toy_skeleton_batch(parents_list: Sequence[Sequence[int]], bucket: int, model_config,
                       seed: int = 0) -> SkeletonBatch:
    rng = np.random.default_rng(seed)
    descs = [toy_descriptors(p, model_config.m, seed + i) for i, p in enumerate(parents_list)]
    names = [rng.normal(size=(len(p), model_config.name_dim)).astype(np.float32) for p in parents_list]
    return build_skeleton_batch(descs, names, bucket, max_hops=model_config.max_hops,
                                max_depth=model_config.max_depth)


def toy_inputs(model_config, batch: int = 1, frames: int | None = None, joints: int | None = None,
               text_len: int = 8, seed: int = 0):
    """(x_tau, tau, skel, text_tokens, text_mask, frame_mask, drop_text) for a batch of random
    trees with `joints` joints each (all valid)."""
    t = frames or model_config.num_frames
    jn = joints or min(model_config.joint_buckets)
    rng = np.random.default_rng(seed)
    sb = toy_skeleton_batch([random_parents(jn, seed + i) for i in range(batch)], jn, model_config, seed)
    rest_dim = option(model_config, "rest_dim")
    if rest_dim != 3:  # a wider rest vector (the released 12-channel rest frame): random values
        wide = lambda: rng.normal(size=(batch, jn, rest_dim)).astype(np.float32)
        sb = sb.replace(rest_positions=wide(), parent_rest_positions=wide())
    x = rng.normal(size=(batch, t, jn, model_config.feature_dim)).astype(np.float32)
    tau = rng.uniform(size=(batch,)).astype(np.float32)
    text = rng.normal(size=(batch, text_len, model_config.text_dim)).astype(np.float32)
    return (x, tau, sb, text, np.ones((batch, text_len), bool), np.ones((batch, t), bool),
            np.zeros((batch,), bool))


def perturb_zero_params(params, seed: int = 0, scale: float = 0.3):
    """Replaces every all-zero leaf (AdaLN-Zero gates, zero-init head, biases) by noise.

    At init the network is the identity with a zero output; tests and notebooks use this to get
    a non-trivial network in which every branch is exercised.
    """
    leaves, treedef = jax.tree.flatten(params)
    keys = jax.random.split(jax.random.key(seed), len(leaves))
    out = [scale * jax.random.normal(k, x.shape, x.dtype) if not np.any(np.asarray(x)) else x
           for k, x in zip(keys, leaves)]
    return jax.tree.unflatten(treedef, out)
