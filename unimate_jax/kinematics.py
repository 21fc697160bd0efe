"""Forward kinematics on BFS-ordered trees (and its rotational inverse).

Rest rotations are identity (see `unimate_jax.skeleton`), so a joint's world transform is
`W_j = W_parent(j) @ [R_j | t_j]` with `R_j` its local rotation and `t_j` its local translation
(the rest offset or a per-frame translation channel); row 0 holds the root's world transform.

The numpy path is vectorised per depth level: the joints of one depth have their parents in
earlier levels, so each level is one gather of the parents' world transforms, one batched matmul
and one update (a slice in BFS order, where each level is a contiguous block).
The `jax.numpy` path (jit/grad friendly, indices are static numpy arrays derived from `parents`)
uses pointer doubling instead: ceil(log2(depth + 1)) full-width gather+matmul steps, so the traced
graph stays tiny even for a 128-joint chain (one op per level would mean 127 of them and ~17 s of
compile time on CPU; doubling needs 7).
"""
from __future__ import annotations

import numpy as np

from unimate_jax import rotations as rot
from unimate_jax.errors import UnimateError


class KinematicsError(UnimateError, ValueError):
    """Shapes of parents / rotations / translations do not agree, or parents are not BFS."""


def depth_levels(parents) -> list:
    """Joint groups per depth >= 1, each a slice (contiguous, the BFS case) or an index array.

    Any topological order (parents[j] < j) works; BFS order gives contiguous slices.
    """
    parents = np.asarray(parents, dtype=np.int64)
    j = parents.shape[0]
    if parents.ndim != 1 or j == 0:
        raise KinematicsError(f"parents must be a non-empty (J,) array, got shape {parents.shape}")
    if parents[0] != 0 or np.any(parents[1:] >= np.arange(1, j)) or np.any(parents < 0):
        raise KinematicsError("parents must satisfy parents[0] == 0 and 0 <= parents[j] < j")
    depth = np.zeros(j, np.int64)
    for i in range(1, j):
        depth[i] = depth[parents[i]] + 1
    levels = []
    for d in range(1, int(depth.max()) + 1 if j > 1 else 1):
        idx = np.nonzero(depth == d)[0]
        contiguous = idx[-1] - idx[0] + 1 == idx.size
        levels.append(slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx)
    return levels


def _as_matrices(local_rot, xp):
    local_rot = rot._float(local_rot, xp)
    if local_rot.shape[-1:] == (4,):
        return rot.quat_to_matrix(local_rot), True
    if local_rot.shape[-2:] == (3, 3):
        return local_rot, False
    raise KinematicsError(f"local rotations must be (..., J, 4) quaternions or (..., J, 3, 3) "
                          f"matrices, got shape {tuple(local_rot.shape)}")


def forward_kinematics(parents, local_rot, local_trans):
    """World rotations and positions of every joint.

    Args:
      parents: (J,) BFS parents (parents[0] == 0); a numpy array (static under jit).
      local_rot: (..., J, 3, 3) matrices or (..., J, 4) quaternions (w, x, y, z); row 0 is the
        root's world rotation.
      local_trans: (..., J, 3) local translations; row 0 is the root's world position.
    Returns:
      (world_rot (..., J, 3, 3), world_pos (..., J, 3)) in the array module of the inputs.
    """
    xp = rot.array_module(local_rot, local_trans)
    levels = depth_levels(parents)
    parents = np.asarray(parents, dtype=np.int64)
    j = parents.shape[0]
    mats, _ = _as_matrices(local_rot, xp)
    trans = rot._float(local_trans, xp)
    if mats.shape[-3] != j or trans.shape[-2:] != (j, 3):
        raise KinematicsError(f"expected {j} joints: rotations {tuple(mats.shape)}, "
                              f"translations {tuple(trans.shape)}")
    batch = np.broadcast_shapes(mats.shape[:-3], trans.shape[:-2])
    dtype = xp.result_type(mats.dtype, trans.dtype)
    mats = xp.broadcast_to(mats, batch + (j, 3, 3)).astype(dtype)
    trans = xp.broadcast_to(trans, batch + (j, 3)).astype(dtype)
    if xp is np:
        world_rot, world_pos = np.empty_like(mats), np.empty_like(trans)
        world_rot[..., 0, :, :], world_pos[..., 0, :] = mats[..., 0, :, :], trans[..., 0, :]
        for lv in levels:
            p = parents[lv]
            pr = world_rot[..., p, :, :]
            world_rot[..., lv, :, :] = pr @ mats[..., lv, :, :]
            world_pos[..., lv, :] = world_pos[..., p, :] + (pr @ trans[..., lv, :, None])[..., 0]
        return world_rot, world_pos
    return _fk_pointer_doubling(parents, mats, trans, xp)


def _fk_pointer_doubling(parents, mats, trans, xp):
    """jnp FK in ceil(log2(depth + 1)) full-width steps.

    Each joint carries its transform relative to an ancestor `anc` (initially its parent) and
    repeatedly composes with that ancestor's own relative transform, doubling the distance
    covered. A virtual joint J (identity, its own ancestor) sits above the root, so joints that
    already reached it compose with the identity and no masking is needed. Compile time and
    graph size grow with log(depth), not with the number of joints or levels (a 128-joint chain
    is 7 steps); the extra O(J log depth) small matmuls are negligible next to any model.
    """
    j = parents.shape[0]
    anc = np.append(parents, j)
    anc[0] = j
    batch = mats.shape[:-3]
    eye = xp.broadcast_to(xp.eye(3, dtype=mats.dtype), batch + (1, 3, 3))
    r = xp.concatenate([mats, eye], axis=-3)
    p = xp.concatenate([trans, xp.zeros(batch + (1, 3), trans.dtype)], axis=-2)
    while np.any(anc[:j] != j):
        ra = r[..., anc, :, :]
        p = p[..., anc, :] + (ra @ p[..., None])[..., 0]
        r = ra @ r
        anc = anc[anc]
    return r[..., :j, :, :], p[..., :j, :]


def world_positions(animation) -> np.ndarray:
    """(T, J, 3) world joint positions of an `Animation` (translation channels included)."""
    _, pos = forward_kinematics(animation.skeleton.parents, animation.rotations,
                                animation.translations())
    return pos


def world_transforms(animation) -> tuple[np.ndarray, np.ndarray]:
    """((T, J, 3, 3) world rotations, (T, J, 3) world positions) of an `Animation`."""
    return forward_kinematics(animation.skeleton.parents, animation.rotations,
                              animation.translations())


def local_from_world(parents, world_rot):
    """Local rotations from world rotations: L_j = W_parent(j)^T W_j, L_0 = W_0.

    Args:
      parents: (J,) BFS parents.
      world_rot: (..., J, 3, 3) matrices or (..., J, 4) unit quaternions.
    Returns:
      local rotations in the same representation as `world_rot`.
    """
    xp = rot.array_module(world_rot)
    parents = np.asarray(parents, dtype=np.int64)
    world_rot = rot._float(world_rot, xp)
    j = parents.shape[0]
    if world_rot.shape[-1:] == (4,):
        if world_rot.shape[-2] != j:
            raise KinematicsError(f"expected {j} joints, got world rotations {tuple(world_rot.shape)}")
        local = rot.quat_mul(rot.quat_conj(world_rot[..., parents, :]), world_rot)
        return xp.concatenate([world_rot[..., :1, :], local[..., 1:, :]], axis=-2)
    if world_rot.shape[-2:] != (3, 3) or world_rot.shape[-3] != j:
        raise KinematicsError(f"world rotations must be (..., {j}, 3, 3) or (..., {j}, 4), "
                              f"got {tuple(world_rot.shape)}")
    par = world_rot[..., parents, :, :]
    local = xp.swapaxes(par, -1, -2) @ world_rot
    return xp.concatenate([world_rot[..., :1, :, :], local[..., 1:, :, :]], axis=-3)


def linear_blend_skinning(vertices, joints, weights, world_rot, world_pos, rest_positions):
    """Posed vertex positions by linear blend skinning (the bind pose is the rest pose).

    Joint j moves a rest point x to `R_j (x - rest_j) + p_j`; a vertex is the weighted sum of
    its four influences' moves. Works on numpy or `jax.numpy` arrays (jit-able).

    Args:
      vertices: (V, 3) rest positions.
      joints: (V, 4) integer joint indices of the influences.
      weights: (V, 4) skinning weights (rows sum to 1; a zero row collapses to the origin).
      world_rot: (T, J, 3, 3) posed world rotations (`forward_kinematics`).
      world_pos: (T, J, 3) posed world joint positions.
      rest_positions: (J, 3) rest world joint positions.
    Returns:
      (T, V, 3) posed vertices in the array module of the inputs.
    """
    xp = rot.array_module(vertices, joints, weights, world_rot, world_pos, rest_positions)
    verts, w = rot._float(vertices, xp), rot._float(weights, xp)
    r, p, rest = rot._float(world_rot, xp), rot._float(world_pos, xp), rot._float(rest_positions, xp)
    idx = xp.asarray(joints)
    if (verts.ndim != 2 or verts.shape[-1] != 3 or idx.shape != (verts.shape[0], 4)
            or w.shape != idx.shape):
        raise KinematicsError(f"skinning expects vertices (V, 3), joints and weights (V, 4); got "
                              f"{tuple(verts.shape)}, {tuple(idx.shape)}, {tuple(w.shape)}")
    j = rest.shape[0]
    if r.shape[-3:] != (j, 3, 3) or r.ndim != 4 or p.shape != r.shape[:-1]:
        raise KinematicsError(f"skinning expects world_rot (T, {j}, 3, 3) and world_pos "
                              f"(T, {j}, 3); got {tuple(r.shape)}, {tuple(p.shape)}")
    # Per-joint affine [R | p - R rest], blended per vertex before it is applied: one (V, 3, 4)
    # matrix per frame instead of four transformed copies of every vertex.
    trans = p - (r @ rest[..., None])[..., 0]
    affine = xp.concatenate([r, trans[..., None]], axis=-1)  # (T, J, 3, 4)
    blend = xp.einsum("vk,tvkab->tvab", w, affine[:, idx])  # (T, V, 3, 4)
    return (blend[..., :3] @ verts[..., None])[..., 0] + blend[..., 3]
