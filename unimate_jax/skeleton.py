"""Rooted kinematic trees in BFS order and their topology descriptors (paper Sec. 3.1).

A `Skeleton` is always stored in breadth-first order from the root with the self-parent
convention `parents[0] == 0`, so `parents[j] < j` for every `j > 0`. Rest rotations are identity:
`offsets[j]` is the rest translation of joint j in its parent's (world-aligned) frame and
`offsets[0]` the rest position of the root. Importers bake any rest rotation into the offsets
(see `unimate_jax.io.gltf`), so "rotation relative to the rest pose" is just the local rotation.

Descriptors (relations, hop distances, depths, name indices, Laplacian eigenvectors) are pure
numpy, computed once per skeleton and cached by content hash.
"""
from __future__ import annotations

import collections
import dataclasses
import hashlib
import threading
from typing import Sequence

import numpy as np

from unimate_jax import names as names_lib
from unimate_jax.errors import UnimateError

# Pairwise relation types R(i, j): what joint j is to joint i.
REL_SELF, REL_PARENT, REL_CHILD, REL_SIBLING, REL_ANCESTOR, REL_DESCENDANT, REL_OTHER = range(7)
REL_PAD = 7  # padded slots in batches
NUM_RELATIONS = 8
RELATION_NAMES = ("self", "parent", "child", "sibling", "ancestor", "descendant", "other", "pad")


class SkeletonError(UnimateError, ValueError):
    """An impossible skeleton: cycles, several roots, bad parent indices, NaN offsets."""


@dataclasses.dataclass(frozen=True, eq=False)
class Skeleton:
    """A rooted tree in BFS order.

    Attributes:
      parents: (J,) int32, parents[0] == 0 and parents[j] < j for j > 0.
      offsets: (J, 3) float64 local rest translations (offsets[0] = root rest position).
      names: J raw joint names.
      end_sites: ((joint, (x, y, z)), ...) BVH End Site offsets, kept for faithful re-export.
    """

    parents: np.ndarray
    offsets: np.ndarray
    names: tuple[str, ...]
    end_sites: tuple[tuple[int, tuple[float, float, float]], ...] = ()

    def __post_init__(self):
        parents = np.asarray(self.parents, dtype=np.int32)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        j = parents.shape[0]
        if j == 0:
            raise SkeletonError("skeleton has no joints")
        if parents.ndim != 1 or offsets.shape != (j, 3) or len(self.names) != j:
            raise SkeletonError(
                f"inconsistent shapes: parents {parents.shape}, offsets {offsets.shape}, "
                f"{len(self.names)} names (expected (J,), (J, 3), J)")
        if parents[0] != 0 or np.any(parents[1:] >= np.arange(1, j)) or np.any(parents < 0):
            raise SkeletonError("parents must be in BFS order with parents[0] == 0 and "
                                "parents[j] < j; build with Skeleton.from_parents")
        if not np.all(np.isfinite(offsets)):
            bad = int(np.argwhere(~np.isfinite(offsets))[0, 0])
            raise SkeletonError(f"non-finite rest offset at joint {bad} ({self.names[bad]!r})")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_parents(cls, parents: Sequence[int], offsets, names: Sequence[str],
                     end_sites=()) -> tuple["Skeleton", np.ndarray]:
        """Builds a BFS-ordered skeleton from any tree.

        Args:
          parents: (J,) parent index per joint; the root is marked by -1 or by itself.
          offsets: (J, 3) local rest translations.
          names: J names.
          end_sites: ((joint, offset), ...) in the input indexing.
        Returns:
          (skeleton, order) where order[new] = old index, so `x[..., order, :]` reorders
          per-joint arrays into the skeleton's BFS order.
        Raises:
          SkeletonError on several roots, no root, out-of-range parents or cycles.
        """
        parents = np.asarray(parents, dtype=np.int64)
        j = parents.shape[0]
        if j == 0:
            raise SkeletonError("skeleton has no joints")
        roots = [i for i in range(j) if parents[i] < 0 or parents[i] == i]
        if len(roots) != 1:
            raise SkeletonError(f"expected exactly one root, found {len(roots)}"
                                + (f" ({', '.join(repr(names[r]) for r in roots[:5])})" if roots else ""))
        bad = [i for i in range(j) if i not in roots and not 0 <= parents[i] < j]
        if bad:
            raise SkeletonError(f"joint {bad[0]} ({names[bad[0]]!r}) has parent index "
                                f"{parents[bad[0]]} outside [0, {j})")
        children = collections.defaultdict(list)
        for i in range(j):
            if i != roots[0]:
                children[int(parents[i])].append(i)
        order, queue = [], collections.deque([roots[0]])
        while queue:
            i = queue.popleft()
            order.append(i)
            queue.extend(children[i])
        if len(order) != j:
            missing = sorted(set(range(j)) - set(order))
            raise SkeletonError(f"joints unreachable from the root (cycle): "
                                f"{', '.join(repr(names[i]) for i in missing[:5])}")
        order = np.asarray(order, dtype=np.int64)
        new_of_old = np.empty(j, dtype=np.int64)
        new_of_old[order] = np.arange(j)
        new_parents = np.zeros(j, dtype=np.int32)
        new_parents[1:] = new_of_old[parents[order[1:]]]
        ends = tuple((int(new_of_old[k]), tuple(float(v) for v in off)) for k, off in end_sites)
        skel = cls(new_parents, np.asarray(offsets, dtype=np.float64)[order],
                   [names[i] for i in order], tuple(sorted(ends, key=lambda e: e[0])))
        return skel, order

    # ----------------------------------------------------------------- basic properties
    @property
    def num_joints(self) -> int:
        return int(self.parents.shape[0])

    def __len__(self) -> int:
        return self.num_joints

    @property
    def key(self) -> str:
        """Content hash (topology, offsets, names): the cache key of the descriptors."""
        h = hashlib.sha1()
        h.update(self.parents.tobytes())
        h.update(np.ascontiguousarray(self.offsets).tobytes())
        h.update("\0".join(self.names).encode())
        return h.hexdigest()

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.nonzero(self.parents == j)[0] if c != 0]

    @property
    def leaves(self) -> np.ndarray:
        """(L,) indices of joints without children (a single-joint skeleton is its own leaf)."""
        has_child = np.zeros(self.num_joints, bool)
        has_child[self.parents[1:]] = True
        return np.nonzero(~has_child)[0]

    @property
    def rest_positions(self) -> np.ndarray:
        """(J, 3) rest-pose world positions (identity rest rotations: a cumulative sum)."""
        pos = np.zeros_like(self.offsets)
        pos[0] = self.offsets[0]
        for j in range(1, self.num_joints):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos

    @property
    def depths(self) -> np.ndarray:
        """(J,) hop distance from the root."""
        d = np.zeros(self.num_joints, dtype=np.int32)
        for j in range(1, self.num_joints):
            d[j] = d[self.parents[j]] + 1
        return d

    @property
    def bone_lengths(self) -> np.ndarray:
        """(J,) length of the bone ending at each joint (0 for the root)."""
        lengths = np.linalg.norm(self.offsets, axis=-1)
        lengths[0] = 0.0
        return lengths

    def diameter(self) -> float:
        """Topology diameter: the longest joint-to-joint path along the tree, in bone length."""
        if self.num_joints == 1:
            return 0.0
        length = self.bone_lengths
        # Longest path through each joint = two deepest child branches (one pass, leaves up).
        down = np.zeros(self.num_joints)
        best = 0.0
        for j in range(self.num_joints - 1, -1, -1):
            branches = sorted((down[c] + length[c] for c in self.children(j)), reverse=True)
            down[j] = branches[0] if branches else 0.0
            best = max(best, sum(branches[:2]))
        return float(best)

    # ----------------------------------------------------------------- editing
    def with_offsets(self, offsets) -> "Skeleton":
        return dataclasses.replace(self, offsets=np.asarray(offsets, np.float64))

    def scaled(self, factor: float) -> "Skeleton":
        ends = tuple((j, tuple(float(v) * factor for v in off)) for j, off in self.end_sites)
        return dataclasses.replace(self, offsets=self.offsets * factor, end_sites=ends)

    def prune(self, keep) -> tuple["Skeleton", np.ndarray]:
        """Keeps the joints where `keep` is true; a removed joint's subtree is removed too.

        Args:
          keep: (J,) bool mask; keep[0] must be true.
        Returns:
          (skeleton, kept) with kept[new] = old index (BFS order is preserved).
        """
        keep = np.asarray(keep, bool).copy()
        if keep.shape != (self.num_joints,):
            raise SkeletonError(f"keep mask has shape {keep.shape}, expected ({self.num_joints},)")
        if not keep[0]:
            raise SkeletonError("cannot prune the root")
        for j in range(1, self.num_joints):  # BFS order: parents are decided first
            keep[j] &= keep[self.parents[j]]
        kept = np.nonzero(keep)[0]
        new_of_old = -np.ones(self.num_joints, dtype=np.int64)
        new_of_old[kept] = np.arange(kept.size)
        parents = new_of_old[self.parents[kept]]
        parents[0] = 0
        ends = tuple((int(new_of_old[j]), off) for j, off in self.end_sites if keep[j])
        return Skeleton(parents, self.offsets[kept], [self.names[i] for i in kept], ends), kept

    # ----------------------------------------------------------------- descriptors
    def adjacency(self) -> np.ndarray:
        """(J, J) symmetric 0/1 adjacency of the tree."""
        a = np.zeros((self.num_joints,) * 2)
        idx = np.arange(1, self.num_joints)
        a[idx, self.parents[idx]] = a[self.parents[idx], idx] = 1.0
        return a

    def hop_distances(self) -> np.ndarray:
        """(J, J) int32 shortest-path distances in edges, via depths and the lowest common ancestor."""
        anc = self.ancestor_matrix()
        depth = self.depths
        # depth of the LCA(i, j) = number of common ancestors-or-self minus one.
        common = (anc.astype(np.int32) @ anc.T.astype(np.int32)) - 1
        return (depth[:, None] + depth[None, :] - 2 * common).astype(np.int32)

    def ancestor_matrix(self) -> np.ndarray:
        """(J, J) bool, A[i, k] true when k is i or an ancestor of i."""
        j = self.num_joints
        anc = np.eye(j, dtype=bool)
        for i in range(1, j):
            anc[i] |= anc[self.parents[i]]
        return anc

    def relations(self) -> np.ndarray:
        """(J, J) int8 relation type of joint j seen from joint i (REL_* constants)."""
        j = self.num_joints
        anc = self.ancestor_matrix()
        rel = np.full((j, j), REL_OTHER, dtype=np.int8)
        rel[anc.T & ~anc] = REL_DESCENDANT  # j has i as ancestor
        rel[anc & ~anc.T] = REL_ANCESTOR
        same_parent = self.parents[:, None] == self.parents[None, :]
        rel[same_parent] = REL_SIBLING  # root/child pairs match here too; fixed just below
        idx = np.arange(1, j)
        rel[idx, self.parents[idx]] = REL_PARENT
        rel[self.parents[idx], idx] = REL_CHILD
        np.fill_diagonal(rel, REL_SELF)
        return rel

    def laplacian_eigenvectors(self, m: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """The first m non-trivial eigenpairs of L = diag(A 1) - A.

        Returns:
          (eigvecs (J, m) float32, eigvals (m,) float32), zero-padded when J - 1 < m. Each
          eigenvector's sign is fixed (largest-magnitude entry positive, ties to the lower index)
          so that descriptors are reproducible; the model must still not rely on the sign.
        """
        import scipy.linalg  # lazy: keeps scipy out of `unimate inspect` (no spectrum there)

        j = self.num_joints
        a = self.adjacency()
        lap = np.diag(a.sum(1)) - a
        vals, vecs = scipy.linalg.eigh(lap)
        vals, vecs = vals[1:m + 1], vecs[:, 1:m + 1]
        pivot = np.argmax(np.abs(vecs) - 1e-9 * np.arange(j)[:, None], axis=0)
        vecs = vecs * np.sign(vecs[pivot, np.arange(vecs.shape[1])])[None, :]
        out_vecs = np.zeros((j, m), np.float32)
        out_vals = np.zeros((m,), np.float32)
        out_vecs[:, :vecs.shape[1]] = vecs
        out_vals[:vals.shape[0]] = vals
        return out_vecs, out_vals


@dataclasses.dataclass(frozen=True, eq=False)
class Descriptors:
    """Per-skeleton topology descriptors S = {J, P, R, G, D, N, F} (paper Sec. 3.1).

    Attributes:
      parents: (J,) int32.
      rest_positions: (J, 3) float32.
      parent_rest_positions: (J, 3) float32 (the root is its own parent).
      relations: (J, J) int8 (REL_* types).
      hops: (J, J) int32 graph distances.
      depths: (J,) int32.
      standard_names: J standardised joint names.
      name_indices: (J,) int32 into `unimate_jax.names.VOCABULARY`.
      eigvecs: (J, m) float32, eigvals: (m,) float32 Laplacian spectrum (zero padded).
      diameter: topology diameter in the skeleton's units.
    """

    parents: np.ndarray
    rest_positions: np.ndarray
    parent_rest_positions: np.ndarray
    relations: np.ndarray
    hops: np.ndarray
    depths: np.ndarray
    standard_names: tuple[str, ...]
    name_indices: np.ndarray
    eigvecs: np.ndarray
    eigvals: np.ndarray
    diameter: float

    @property
    def num_joints(self) -> int:
        return int(self.parents.shape[0])


_DESCRIPTOR_CACHE: "collections.OrderedDict[tuple[str, int], Descriptors]" = collections.OrderedDict()
_CACHE_SIZE = 4096
_CACHE_LOCK = threading.Lock()  # loader threads share the cache


def descriptors(skeleton: Skeleton, m: int = 8, standard_names: Sequence[str] | None = None) -> Descriptors:
    """Computes (or returns the cached) descriptors of a skeleton.

    Args:
      skeleton: the BFS-ordered skeleton.
      m: number of non-trivial Laplacian eigenvectors.
      standard_names: precomputed standardised names; by default `names.standardize(names)`.
    """
    key = (skeleton.key, m)
    with _CACHE_LOCK:
        hit = _DESCRIPTOR_CACHE.get(key)
        if hit is not None and (standard_names is None or tuple(standard_names) == hit.standard_names):
            _DESCRIPTOR_CACHE.move_to_end(key)
            return hit

    std = tuple(standard_names) if standard_names is not None else tuple(
        names_lib.standardize(skeleton.names))
    rest = skeleton.rest_positions
    vecs, vals = skeleton.laplacian_eigenvectors(m)
    out = Descriptors(
        parents=skeleton.parents,
        rest_positions=rest.astype(np.float32),
        parent_rest_positions=rest[skeleton.parents].astype(np.float32),
        relations=skeleton.relations(),
        hops=skeleton.hop_distances(),
        depths=skeleton.depths,
        standard_names=std,
        name_indices=np.asarray([names_lib.name_index(n) for n in std], np.int32),
        eigvecs=vecs,
        eigvals=vals,
        diameter=skeleton.diameter(),
    )
    with _CACHE_LOCK:
        _DESCRIPTOR_CACHE[key] = out
        if len(_DESCRIPTOR_CACHE) > _CACHE_SIZE:
            _DESCRIPTOR_CACHE.popitem(last=False)
    return out
