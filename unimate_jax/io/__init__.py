"""File formats: BVH and glTF/GLB readers and writers, and `load(path)` dispatching on the suffix.

Importing this package does not import JAX (numpy + pygltflib only).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from unimate_jax.io.bvh import load_bvh, save_bvh
from unimate_jax.io.errors import BVHError, FormatError, GLTFError
from unimate_jax.io.gltf import RiggedAsset, load_gltf, save_gltf

__all__ = ["load", "load_bvh", "save_bvh", "load_gltf", "save_gltf", "RiggedAsset",
           "FormatError", "BVHError", "GLTFError", "SUFFIXES"]

SUFFIXES = (".bvh", ".glb", ".gltf")


def load(path: str | os.PathLike) -> RiggedAsset:
    """Loads any supported file as a `RiggedAsset`.

    .bvh gives an asset with an empty mesh and `animations=[clip]`; .glb/.gltf go through
    `load_gltf`. Other suffixes raise `FormatError`.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        anim = load_bvh(path)
        j = anim.skeleton.num_joints
        return RiggedAsset(anim.skeleton, np.zeros((0, 3)), np.zeros((0, 3), np.int64),
                           np.zeros((0, 4), np.int64), np.zeros((0, 4)), [anim],
                           np.full(j, -1, np.int64), name=path.stem)
    if suffix in (".glb", ".gltf"):
        return load_gltf(path)
    raise FormatError(f"{path}: unsupported file type {path.suffix or '(none)'!r} "
                      f"(expected one of {', '.join(SUFFIXES)}; convert FBX with Blender or assimp)")
