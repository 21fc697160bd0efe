"""`RiggedAsset`: a skinned mesh on a BFS skeleton with its animations, what every reader returns.

`io.load` gives one for BVH (an empty mesh and the clip), glTF/GLB and FBX; `save_gltf` writes
one; the data pipeline (`data.curation`, `data.skinning`) and `animate` take one.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from unimate_jax import kinematics
from unimate_jax.animation import Animation, prune_phantom_joints
from unimate_jax.io.errors import GLTFError
from unimate_jax.skeleton import Skeleton


@dataclasses.dataclass(frozen=True, eq=False)
class RiggedAsset:
    """A skinned mesh on a BFS skeleton, with its animations.

    Attributes:
      skeleton: BFS skeleton with identity rest rotations (the bind pose).
      vertices: (V, 3) float64 rest (bind) positions in the skeleton's world frame.
      faces: (F, 3) int64 triangle vertex indices.
      joints: (V, 4) int64 skeleton joint indices of the four influences.
      weights: (V, 4) float64 skinning weights (rows sum to 1, or 0 for unskinned vertices).
      animations: clips on `skeleton` (rest-relative rotations).
      joint_nodes: (J,) int64 glTF node index of each joint (-1 when not from a glTF node).
      name: asset name (file stem).
    """

    skeleton: Skeleton
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    animations: list = dataclasses.field(default_factory=list)
    joint_nodes: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        j = self.skeleton.num_joints
        v = np.asarray(self.vertices, np.float64).reshape(-1, 3)
        f = np.asarray(self.faces, np.int64).reshape(-1, 3)
        jt = np.asarray(self.joints, np.int64).reshape(-1, 4)
        w = np.asarray(self.weights, np.float64).reshape(-1, 4)
        nodes = (np.full(j, -1, np.int64) if self.joint_nodes is None
                 else np.asarray(self.joint_nodes, np.int64))
        for name, val in (("vertices", v), ("faces", f), ("joints", jt), ("weights", w),
                          ("joint_nodes", nodes), ("animations", list(self.animations))):
            object.__setattr__(self, name, val)
        if jt.shape[0] != v.shape[0] or w.shape[0] != v.shape[0]:
            raise GLTFError(f"asset {self.name!r}: {v.shape[0]} vertices but joints {jt.shape} "
                            f"and weights {w.shape}")
        if nodes.shape != (j,):
            raise GLTFError(f"asset {self.name!r}: joint_nodes has shape {nodes.shape}, expected ({j},)")
        if jt.size and (jt.min() < 0 or jt.max() >= j):
            raise GLTFError(f"asset {self.name!r}: vertex joint index outside [0, {j})")
        if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
            raise GLTFError(f"asset {self.name!r}: face index outside [0, {v.shape[0]})")
        for a in self.animations:
            if a.skeleton.num_joints != j:
                raise GLTFError(f"asset {self.name!r}: animation {a.name!r} has "
                                f"{a.skeleton.num_joints} joints, the skeleton {j}")

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    def joint_weights(self) -> np.ndarray:
        """(J,) cumulative skinning weight of every joint."""
        total = np.zeros(self.skeleton.num_joints)
        np.add.at(total, self.joints.reshape(-1), self.weights.reshape(-1))
        return total

    def zero_weight_joints(self) -> np.ndarray:
        """Indices of joints that deform no vertex (helpers, IK targets, end bones)."""
        return np.nonzero(self.joint_weights() <= 0.0)[0]

    def prune_zero_weight(self) -> "RiggedAsset":
        """Removes zero-weight joints whose whole subtree is zero-weight (phantom joints).

        The root is always kept; joint indices of vertices and animations are remapped.
        """
        skel = self.skeleton
        new_skel, anims, kept = prune_phantom_joints(skel, self.animations, self.joint_weights())
        new_of_old = np.zeros(skel.num_joints, np.int64)  # pruned joints only carry weight 0
        new_of_old[kept] = np.arange(kept.size)
        return dataclasses.replace(self, skeleton=new_skel, joints=new_of_old[self.joints],
                                   animations=anims, joint_nodes=self.joint_nodes[kept])

    def skinning_matrices(self, animation: Animation) -> np.ndarray:
        """(T, J, 4, 4) linear-blend-skinning matrices: rest world -> posed world per joint."""
        world_rot, world_pos = kinematics.world_transforms(animation)
        t, j = world_pos.shape[:2]
        m = np.zeros((t, j, 4, 4))
        m[..., :3, :3] = world_rot
        m[..., :3, 3] = world_pos - np.einsum("tjab,jb->tja", world_rot, self.skeleton.rest_positions)
        m[..., 3, 3] = 1.0
        return m

    def deform(self, animation: Animation) -> np.ndarray:
        """(T, V, 3) skinned vertex positions (linear blend skinning)."""
        m = self.skinning_matrices(animation)  # (T, J, 4, 4)
        blend = np.einsum("vk,tvkab->tvab", self.weights, m[:, self.joints])
        return np.einsum("tvab,vb->tva", blend[..., :3, :3], self.vertices) + blend[..., :3, 3]
