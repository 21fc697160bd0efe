"""Padded batch pytrees fed to TADiT, and their host-side (numpy) builder.

Skeletons of different sizes share a batch by padding joints to a bucket; every padded slot is
flagged by `joint_mask` and carries REL_PAD relations and the `max_hops + 1` hop bucket, so the
model never sees it as real. The root is flagged by `root_mask`, never by its index.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from flax import struct

from unimate_jax.config_loading import model_section
from unimate_jax.data.buckets import DEFAULT_JOINT_BUCKETS, BatchError, joint_bucket
from unimate_jax.skeleton import REL_PAD, Descriptors

__all__ = ["DEFAULT_JOINT_BUCKETS", "BatchError", "joint_bucket", "SkeletonBatch", "MotionBatch", "Batch",
           "build_skeleton_batch", "validate", "validate_skeleton", "validate_motion", "validate_sampler_inputs"]


@struct.dataclass
class SkeletonBatch:
    """Per-skeleton conditioning, padded to J joints.

    Attributes:
      rest_positions: (B, J, 3) float32.
      parent_rest_positions: (B, J, 3) float32.
      relations: (B, J, J) int32 REL_* types, REL_PAD on padded pairs.
      hops: (B, J, J) int32 clipped to max_hops; padded pairs use max_hops + 1.
      depths: (B, J) int32 clipped to max_depth.
      name_emb: (B, J, Dn) float32 text embeddings of the standardised joint names.
      eigvecs: (B, J, m) float32 Laplacian eigenvectors (zero rows on padded joints).
      joint_mask: (B, J) bool, true on real joints.
      root_mask: (B, J) bool, true on the root.
    """

    rest_positions: np.ndarray
    parent_rest_positions: np.ndarray
    relations: np.ndarray
    hops: np.ndarray
    depths: np.ndarray
    name_emb: np.ndarray
    eigvecs: np.ndarray
    joint_mask: np.ndarray
    root_mask: np.ndarray


@struct.dataclass
class MotionBatch:
    """Motion and text of a training batch.

    Attributes:
      x1: (B, T, J, 12) float32 normalised motion features (zeros on padding).
      frame_mask: (B, T) bool, true on real frames.
      text_tokens: (B, L, Dt) float32 frozen text-encoder outputs.
      text_mask: (B, L) bool.
    """

    x1: np.ndarray
    frame_mask: np.ndarray
    text_tokens: np.ndarray
    text_mask: np.ndarray


@struct.dataclass
class Batch:
    """One training batch: `skeleton` (SkeletonBatch) and `motion` (MotionBatch)."""

    skeleton: SkeletonBatch
    motion: MotionBatch


def build_skeleton_batch(descriptors_list: Sequence[Descriptors],
                         name_embeddings_list: Sequence[np.ndarray],
                         joint_bucket: int, *, max_hops: int = 32,
                         max_depth: int = 32) -> SkeletonBatch:
    """Pads per-skeleton descriptors into one SkeletonBatch (numpy, on the host).

    Args:
      descriptors_list: B `Descriptors` (from `unimate_jax.skeleton.descriptors`).
      name_embeddings_list: B arrays (J_b, Dn), one text embedding per joint name.
      joint_bucket: padded joint count J (e.g. from `joint_bucket(max J_b)`).
      max_hops, max_depth: clipping of hop distances and depths (config.model values).
    """
    if len(descriptors_list) != len(name_embeddings_list) or not descriptors_list:
        raise BatchError(f"got {len(descriptors_list)} descriptors and "
                         f"{len(name_embeddings_list)} name-embedding arrays; expected the same "
                         f"number, at least one")
    b, jp = len(descriptors_list), int(joint_bucket)
    m = descriptors_list[0].eigvecs.shape[1]
    dn = np.asarray(name_embeddings_list[0]).shape[-1]
    out = dict(
        rest_positions=np.zeros((b, jp, 3), np.float32),
        parent_rest_positions=np.zeros((b, jp, 3), np.float32),
        relations=np.full((b, jp, jp), REL_PAD, np.int32),
        hops=np.full((b, jp, jp), max_hops + 1, np.int32),
        depths=np.zeros((b, jp), np.int32),
        name_emb=np.zeros((b, jp, dn), np.float32),
        eigvecs=np.zeros((b, jp, m), np.float32),
        joint_mask=np.zeros((b, jp), bool),
        root_mask=np.zeros((b, jp), bool),
    )
    for i, (d, emb) in enumerate(zip(descriptors_list, name_embeddings_list)):
        j = d.num_joints
        if j > jp:
            raise BatchError(f"skeleton {i} has {j} joints, more than the joint bucket {jp}")
        emb = np.asarray(emb, np.float32)
        if emb.shape != (j, dn):
            raise BatchError(f"name_emb of skeleton {i}: expected shape ({j}, {dn}), found {emb.shape}")
        if d.eigvecs.shape != (j, m):
            raise BatchError(f"eigvecs of skeleton {i}: expected shape ({j}, {m}), found {d.eigvecs.shape}")
        out["rest_positions"][i, :j] = d.rest_positions
        out["parent_rest_positions"][i, :j] = d.parent_rest_positions
        out["relations"][i, :j, :j] = d.relations
        out["hops"][i, :j, :j] = np.minimum(d.hops, max_hops)
        out["depths"][i, :j] = np.minimum(d.depths, max_depth)
        out["name_emb"][i, :j] = emb
        out["eigvecs"][i, :j] = d.eigvecs
        out["joint_mask"][i, :j] = True
        out["root_mask"][i, 0] = True  # descriptors are BFS ordered: the root is row 0
    return SkeletonBatch(**out)


def _check(name: str, value, shape: tuple, dtype_kind: str) -> None:
    found = tuple(np.shape(value))
    if len(found) != len(shape) or any(e is not None and e != f for e, f in zip(shape, found)):
        want = "(" + ", ".join("?" if e is None else str(e) for e in shape) + ")"
        raise BatchError(f"{name}: expected shape {want}, found {found}")
    kind = np.dtype(value.dtype).kind
    accepts = {"f": kind == "f" or str(value.dtype) == "bfloat16", "i": kind in "iu", "b": kind == "b"}
    if not any(accepts[k] for k in dtype_kind):  # dtype_kind: one or more of "f", "i", "b"
        want = " or ".join({"f": "float", "i": "int", "b": "bool"}[k] for k in dtype_kind)
        raise BatchError(f"{name}: expected a {want} array, found dtype {value.dtype}")


def validate_skeleton(skel: SkeletonBatch, model_config) -> tuple[int, int]:
    """Checks a SkeletonBatch against the model config; returns (B, J)."""
    b, j = np.shape(skel.joint_mask) if np.ndim(skel.joint_mask) == 2 else (None, None)
    if b is None:
        raise BatchError(f"skeleton.joint_mask: expected shape (B, J), found {np.shape(skel.joint_mask)}")
    m, dn = model_config.m, model_config.name_dim
    _check("skeleton.rest_positions", skel.rest_positions, (b, j, 3), "f")
    _check("skeleton.parent_rest_positions", skel.parent_rest_positions, (b, j, 3), "f")
    _check("skeleton.relations", skel.relations, (b, j, j), "i")
    _check("skeleton.hops", skel.hops, (b, j, j), "i")
    _check("skeleton.depths", skel.depths, (b, j), "i")
    _check("skeleton.name_emb", skel.name_emb, (b, j, dn), "f")
    _check("skeleton.eigvecs", skel.eigvecs, (b, j, m), "f")
    _check("skeleton.joint_mask", skel.joint_mask, (b, j), "b")
    _check("skeleton.root_mask", skel.root_mask, (b, j), "b")
    return b, j


def validate(batch, config) -> None:
    """Checks shapes and dtypes of a `Batch` (or a lone SkeletonBatch / MotionBatch pair).

    Args:
      batch: `Batch`, or `SkeletonBatch`.
      config: the full config (uses config.model) or the model section.
    Raises:
      BatchError naming the field, the expected and the found shape or dtype.
    """
    mc = model_section(config)
    skel = batch.skeleton if isinstance(batch, Batch) else batch
    b, j = validate_skeleton(skel, mc)
    if isinstance(batch, Batch):
        validate_motion(batch.motion, mc, b, j)


def validate_motion(motion: MotionBatch, model_config, b: int, j: int) -> None:
    if np.ndim(motion.x1) != 4:
        raise BatchError(f"motion.x1: expected shape ({b}, T, {j}, {model_config.feature_dim}), "
                         f"found {np.shape(motion.x1)}")
    t = np.shape(motion.x1)[1]
    _check("motion.x1", motion.x1, (b, t, j, model_config.feature_dim), "f")
    _check("motion.frame_mask", motion.frame_mask, (b, t), "b")
    _check("motion.text_mask", motion.text_mask, (b, None), "b")
    length = np.shape(motion.text_mask)[1]
    _check("motion.text_tokens", motion.text_tokens, (b, length, model_config.text_dim), "f")


def validate_sampler_inputs(skel: SkeletonBatch, text_tokens, text_mask, frame_mask,
                            config) -> tuple[int, int, int]:
    """Checks the sampler's conditioning against the model config; returns (B, T, J).

    Host-side shape/dtype checks only (no device work), so a wrong input is one `BatchError`
    naming the field instead of a shape error from inside the traced model. The masks may be
    bool or integer (the sampler casts them).
    """
    mc = model_section(config)
    b, j = validate_skeleton(skel, mc)
    _check("frame_mask", frame_mask, (b, None), "bi")
    _check("text_mask", text_mask, (b, None), "bi")
    _check("text_tokens", text_tokens, (b, np.shape(text_mask)[1], mc.text_dim), "f")
    return b, int(np.shape(frame_mask)[1]), j
