"""Reading a skinned, animated glTF / GLB into a `RiggedAsset` (`load_gltf`).

Reading turns a node graph with arbitrary rest transforms into the project's skeleton
convention (BFS order, identity rest rotations, see `unimate_jax.skeleton`):

- The rest pose is the bind pose: joint j's bind world matrix is `inverse(IBM_j)` from its
  skin (the node's rest world transform when a skin has no inverse bind matrices, or for a
  root added above several skin roots). Offsets are differences of bind world positions, so
  `offsets[j] = A_bind(parent) @ t_j` with `A` the parent's full rest linear part (rotation and
  scale baked in).
- Animated node transforms are sampled at a common fps (LINEAR with slerp for rotations, STEP,
  CUBICSPLINE Hermite), pushed through the whole node graph (nodes above and between joints
  included), and each joint's world linear part is made rest-relative, `D_j = A_j(t) A_bind_j^-1`
  (a rotation whenever the scales are those of the bind pose). Local rotations are
  `L'_j = D_parent^T D_j`, the form `G_rest(p) L_j L_rest_j^-1 G_rest(p)^-1` of the design notes,
  so FK world positions and the skinning matrices `[D_j | p_j(t) - D_j p_j_bind]` equal glTF's
  `G_j(t) IBM_j`.
- Animated scale is ignored with a `UserWarning` when it differs from the rest scale (skeletal
  motion here is rotations and translations only).
- Several skins / disconnected trees: the tree with the largest cumulative skinning weight is
  kept (paper Alg. 1, single-tree pruning); vertex joint indices are remapped and meshes bound to
  other trees are dropped. Zero-weight helper joints are kept (see
  `RiggedAsset.zero_weight_joints` / `prune_zero_weight`).
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.io.asset import RiggedAsset
from unimate_jax.io.errors import GLTFError
from unimate_jax.io.gltf.document import (UNSUPPORTED_EXTENSIONS, Document, NodeGraph, polar_rotation,
                                          trs_matrix)
from unimate_jax.skeleton import Skeleton

def load_gltf(path: str | os.PathLike, fps: float = 30.0) -> RiggedAsset:
    """Reads a skinned glTF 2.0 / GLB asset.

    Args:
      path: .glb or .gltf file (external buffers are resolved next to it).
      fps: the common rate at which every animation channel is sampled.
    Returns:
      A `RiggedAsset` (BFS skeleton with identity rest rotations, merged mesh, animations).
    Raises:
      GLTFError naming the file and the node / accessor at fault.
    """
    path = Path(path)
    doc = Document(path)
    try:
        return read_document(doc, fps)[0]
    except GLTFError:
        raise
    except (TypeError, KeyError, IndexError, AttributeError, ValueError) as e:
        # Properties of the wrong JSON type (a string where an index belongs, ...).
        raise GLTFError(f"{path}: malformed glTF ({type(e).__name__}: {e})") from None


def skin_joint_count(path) -> int:
    """Distinct joint nodes over all skins of a glTF/GLB, before `load_gltf` keeps one tree
    (curation reports how many it dropped). Reads only the JSON; raises GLTFError / OSError."""
    doc = Document(Path(path))
    try:
        return len({int(j) for s in (doc.raw.get("skins") or []) for j in (s.get("joints") or [])})
    except (TypeError, ValueError, AttributeError) as e:
        raise doc.error(f"malformed skins ({type(e).__name__}: {e})") from None


def read_document(doc: Document, fps: float, animations: bool = True) -> tuple[RiggedAsset, NodeGraph, np.ndarray]:
    """(asset, node graph, (J, 4, 4) bind world matrices of the skeleton's joints).

    `animations=False` skips sampling the clips (writers need only the rig).
    """
    path, gltf = doc.path, doc.gltf
    if not (np.isfinite(fps) and fps > 0):
        raise doc.error(f"fps must be positive, got {fps}")
    unsupported = sorted(set(gltf.extensionsRequired or []) & UNSUPPORTED_EXTENSIONS)
    if unsupported:
        raise doc.error(f"requires unsupported extension {unsupported[0]} (decompress the file "
                        "first, e.g. with gltf-transform)")
    graph = NodeGraph(doc)
    if not gltf.skins:
        raise doc.error("no skin: the asset has no skeleton bound to a mesh")

    # ---- joints of every skin, bind matrices, and one root per skin
    bind: dict[int, np.ndarray] = {}
    skin_root: list[int] = []
    for s, skin in enumerate(gltf.skins):
        joints = list(skin.joints or [])
        label = f"skin {s}" + (f" ({skin.name!r})" if skin.name else "")
        if not joints:
            raise doc.error(f"{label} has no joints")
        for jn in joints:
            if not 0 <= jn < graph.n:
                raise doc.error(f"{label} lists joint node {jn}, but there are {graph.n} nodes")
        if skin.inverseBindMatrices is not None:
            ibm = doc.accessor(skin.inverseBindMatrices, f"{label} inverseBindMatrices")
            if ibm.shape != (len(joints), 16):
                raise doc.error(f"accessor {skin.inverseBindMatrices} ({label} inverseBindMatrices) "
                                f"has {ibm.shape[0]} x {ibm.shape[1]} values, expected "
                                f"{len(joints)} MAT4")
            mats = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
            try:
                inv = np.linalg.inv(mats)
            except np.linalg.LinAlgError:
                raise doc.error(f"accessor {skin.inverseBindMatrices} ({label} "
                                "inverseBindMatrices) has a singular matrix") from None
            for jn, m in zip(joints, inv):
                bind.setdefault(jn, m)
        joint_set = set(joints)
        roots = [jn for jn in joints if not any(a in joint_set for a in graph.ancestors(jn))]
        roots = sorted(set(roots))
        if len(roots) > 1:
            common = set(graph.ancestors(roots[0]))
            for r in roots[1:]:
                common &= set(graph.ancestors(r))
            if not common:
                names = ", ".join(doc.node_name(r) for r in roots[:4])
                raise doc.error(f"{label} has several root joints ({names}) with no common parent node")
            skin_root.append(max(common, key=lambda a: graph.depth[a]))  # lowest common ancestor
        else:
            skin_root.append(roots[0])
    for s, skin in enumerate(gltf.skins):
        for jn in list(skin.joints) + [skin_root[s]]:
            bind.setdefault(jn, graph.world_rest[jn])
    joint_nodes = sorted(bind)  # node order: deterministic sibling order in the BFS

    # ---- forest over all joints: a joint's parent is its nearest joint ancestor
    joint_parent = {}
    joint_set_all = set(joint_nodes)
    for jn in joint_nodes:
        joint_parent[jn] = next((a for a in graph.ancestors(jn) if a in joint_set_all), -1)

    def tree_of(jn):
        while joint_parent[jn] >= 0:
            jn = joint_parent[jn]
        return jn

    # ---- skinned primitives
    prims = []  # (skin, positions, node ids (V,4), weights (V,4), faces)
    for ni, node in enumerate(gltf.nodes or []):
        if node.mesh is None or node.skin is None:
            continue
        if not 0 <= node.mesh < len(gltf.meshes or []):
            raise doc.error(f"{doc.node_name(ni)} refers to missing mesh {node.mesh}")
        if not 0 <= node.skin < len(gltf.skins):
            raise doc.error(f"{doc.node_name(ni)} refers to missing skin {node.skin}")
        skin_joints = np.asarray(gltf.skins[node.skin].joints, np.int64)
        for pi, prim in enumerate(gltf.meshes[node.mesh].primitives):
            prims.append((node.skin,) + _read_primitive(doc, prim, f"mesh {node.mesh} primitive {pi}",
                                                         skin_joints))

    # ---- single-tree pruning: keep the tree with the largest cumulative skinning weight
    trees = sorted({tree_of(jn) for jn in joint_nodes})
    node_weight = np.zeros(graph.n)
    for _, _, nodes_v, w, _ in prims:
        node_weight += np.bincount(nodes_v.reshape(-1), w.reshape(-1), minlength=graph.n)
    weight = {t: 0.0 for t in trees}
    size = {t: 0 for t in trees}
    for jn in joint_nodes:
        size[tree_of(jn)] += 1
        weight[tree_of(jn)] += float(node_weight[jn])
    keep_tree = max(trees, key=lambda t: (weight[t], size[t], -t))
    kept_nodes = [jn for jn in joint_nodes if tree_of(jn) == keep_tree]

    # ---- skeleton from bind world positions
    index = {jn: k for k, jn in enumerate(kept_nodes)}
    parents = [index[joint_parent[jn]] if joint_parent[jn] >= 0 else -1 for jn in kept_nodes]
    bind_pos = np.asarray([bind[jn][:3, 3] for jn in kept_nodes])
    offsets = bind_pos - np.where(np.asarray(parents)[:, None] >= 0,
                                  bind_pos[np.maximum(parents, 0)], 0.0)
    names = [gltf.nodes[jn].name or f"node_{jn}" for jn in kept_nodes]
    skel, order = Skeleton.from_parents(parents, offsets, names)
    node_of_joint = np.asarray(kept_nodes, np.int64)[order]

    # ---- merged mesh of the kept tree
    verts, faces, vj, vw = [], [], [], []
    base = 0
    joint_of_node = np.zeros(graph.n, np.int64)  # influences outside the tree carry no weight
    joint_of_node[node_of_joint] = np.arange(node_of_joint.size)
    for s, pos, nodes_v, w, f in prims:
        if tree_of(skin_root[s]) != keep_tree:
            continue
        verts.append(pos)
        vj.append(joint_of_node[nodes_v])
        vw.append(w)
        faces.append(f + base)
        base += pos.shape[0]
    cat = lambda xs, shape, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(shape, dt)
    vertices = cat(verts, (0, 3), np.float64)
    vjoints = cat(vj, (0, 4), np.int64)
    vweights = cat(vw, (0, 4), np.float64)
    sums = vweights.sum(1, keepdims=True)
    vweights = np.where(sums > 0, vweights / np.where(sums > 0, sums, 1.0), 0.0)

    # ---- animations
    bind_kept = np.stack([bind[int(jn)] for jn in node_of_joint])
    anims = []
    for ai, anim in enumerate((gltf.animations or []) if animations else []):
        anims.append(_sample_animation(doc, graph, ai, anim, fps, skel, node_of_joint, bind_kept))
    asset = RiggedAsset(skel, vertices, cat(faces, (0, 3), np.int64), vjoints, vweights, anims,
                        node_of_joint, name=path.stem)
    return asset, graph, bind_kept


def _read_primitive(doc: Document, prim, where: str, skin_joints: np.ndarray):
    attrs = prim.attributes
    if attrs is None or attrs.POSITION is None:
        raise doc.error(f"{where} has no POSITION")
    pos = doc.accessor(attrs.POSITION, f"{where} POSITION")
    v = pos.shape[0]
    infl_j, infl_w = [], []
    for k in range(4):
        ja, wa = getattr(attrs, f"JOINTS_{k}", None), getattr(attrs, f"WEIGHTS_{k}", None)
        if ja is None and wa is None:
            break
        if ja is None or wa is None:
            raise doc.error(f"{where} has JOINTS_{k} or WEIGHTS_{k} without the other")
        jv = doc.accessor(ja, f"{where} JOINTS_{k}")
        wv = doc.accessor(wa, f"{where} WEIGHTS_{k}")
        if jv.shape != (v, 4) or wv.shape != (v, 4):
            raise doc.error(f"{where}: JOINTS_{k}/WEIGHTS_{k} must be VEC4 with {v} elements")
        if jv.dtype.kind == "f":
            raise doc.error(f"accessor {ja} ({where} JOINTS_{k}) must hold unsigned integers")
        if jv.size and (jv.min() < 0 or jv.max() >= len(skin_joints)):
            raise doc.error(f"accessor {ja} ({where} JOINTS_{k}) indexes joint "
                            f"{int(jv.max())} of a skin with {len(skin_joints)} joints")
        infl_j.append(jv)
        infl_w.append(wv)
    if not infl_j:
        raise doc.error(f"{where} is bound to a skin but has no JOINTS_0/WEIGHTS_0")
    jv, wv = np.concatenate(infl_j, 1), np.concatenate(infl_w, 1)
    if jv.shape[1] > 4:  # keep the four largest influences
        top = np.argsort(-wv, axis=1, kind="stable")[:, :4]
        jv, wv = np.take_along_axis(jv, top, 1), np.take_along_axis(wv, top, 1)
    nodes_v = skin_joints[jv]
    mode = 4 if prim.mode is None else prim.mode
    if prim.indices is not None:
        idx = doc.accessor(prim.indices, f"{where} indices")[:, 0].astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= v):
            raise doc.error(f"accessor {prim.indices} ({where} indices) has an index outside [0, {v})")
    else:
        idx = np.arange(v)
    if mode == 4:
        faces = idx[: idx.size // 3 * 3].reshape(-1, 3)
    elif mode == 5 and idx.size >= 3:  # strip: flip every other triangle to keep the winding
        k = np.arange(idx.size - 2)
        faces = np.stack([idx[k], idx[k + 1 + (k % 2)], idx[k + 2 - (k % 2)]], 1)
    elif mode == 6 and idx.size >= 3:
        k = np.arange(1, idx.size - 1)
        faces = np.stack([np.full(k.size, idx[0]), idx[k], idx[k + 1]], 1)
    else:  # points / lines: skinned vertices without faces
        faces = np.zeros((0, 3), np.int64)
    return pos, nodes_v, wv, faces


def _sample_channel(doc: Document, sampler, label: str, path: str, times: np.ndarray) -> np.ndarray:
    """Values of one channel at `times`, (T, C) (quaternions xyzw, unit norm)."""
    key_t = doc.accessor(sampler.input, f"{label} input")[:, 0]
    out = doc.accessor(sampler.output, f"{label} output")
    interp = sampler.interpolation or "LINEAR"
    k = key_t.size
    if k == 0:
        raise doc.error(f"accessor {sampler.input} ({label} input) has no keyframes")
    if np.any(np.diff(key_t) < 0):
        raise doc.error(f"accessor {sampler.input} ({label} input) keyframe times decrease")
    if interp == "CUBICSPLINE":
        if out.shape[0] != 3 * k:
            raise doc.error(f"accessor {sampler.output} ({label} output) has {out.shape[0]} values, "
                            f"CUBICSPLINE needs {3 * k} (in-tangent, value, out-tangent per key)")
        out = out.reshape(k, 3, -1)
        values, in_tan, out_tan = out[:, 1], out[:, 0], out[:, 2]
    elif interp in ("LINEAR", "STEP"):
        if out.shape[0] != k:
            raise doc.error(f"accessor {sampler.output} ({label} output) has {out.shape[0]} values "
                            f"for {k} keyframes")
        values = out
    else:
        raise doc.error(f"{label}: unknown interpolation {interp!r}")
    is_rot = path == "rotation"
    if k == 1:
        res = np.broadcast_to(values[0], (times.size, values.shape[1])).copy()
    elif interp == "STEP":
        res = values[np.clip(np.searchsorted(key_t, times, side="right") - 1, 0, k - 1)]
    else:
        i = np.clip(np.searchsorted(key_t, times, side="right") - 1, 0, k - 2)
        dt = key_t[i + 1] - key_t[i]
        u = np.clip((times - key_t[i]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0)
        if interp == "LINEAR":
            if is_rot:
                q0, q1 = np.roll(values[i], 1, -1), np.roll(values[i + 1], 1, -1)  # -> wxyz
                res = np.roll(rot.quat_slerp(q0, q1, u), -1, -1)
            else:
                res = values[i] + u[:, None] * (values[i + 1] - values[i])
        else:  # CUBICSPLINE: Hermite with tangents scaled by the key interval (glTF spec)
            u2, u3 = u * u, u * u * u
            h = [2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2]
            res = (h[0][:, None] * values[i] + (h[1] * dt)[:, None] * out_tan[i]
                   + h[2][:, None] * values[i + 1] + (h[3] * dt)[:, None] * in_tan[i + 1])
    if is_rot:
        res = res / np.maximum(np.linalg.norm(res, axis=-1, keepdims=True), 1e-30)
    return res


def _sample_animation(doc: Document, graph: NodeGraph, ai: int, anim, fps: float, skel: Skeleton,
                      node_of_joint: np.ndarray, bind: np.ndarray) -> Animation:
    label = f"animation {ai}" + (f" ({anim.name!r})" if anim.name else "")
    samplers = anim.samplers or []
    channels = []
    for ci, ch in enumerate(anim.channels or []):
        node, path = ch.target.node, ch.target.path
        if path not in ("translation", "rotation", "scale") or node is None:
            continue  # morph weights and pointer extensions do not move joints
        if not 0 <= node < graph.n:
            raise doc.error(f"{label} channel {ci} targets missing node {node}")
        if not 0 <= ch.sampler < len(samplers):
            raise doc.error(f"{label} channel {ci} refers to missing sampler {ch.sampler}")
        if node in graph.matrix:
            raise doc.error(f"{label} channel {ci} animates {doc.node_name(node)}, which has a "
                            "matrix (glTF allows TRS animation only)")
        channels.append((ci, node, path, samplers[ch.sampler]))
    starts, ends = [], []
    for ci, _, _, smp in channels:
        key_t = doc.accessor(smp.input, f"{label} channel {ci} input")[:, 0]
        if key_t.size:
            starts.append(key_t.min())
            ends.append(key_t.max())
    t0, t1 = (min(starts), max(ends)) if starts else (0.0, 0.0)
    num = int(np.floor((t1 - t0) * fps + 1e-3)) + 1  # float32 key times: 200/30 -> 199.99999
    times = t0 + np.arange(num) / fps
    n = graph.n
    t = np.broadcast_to(graph.t, (num, n, 3)).copy()
    r = np.broadcast_to(graph.r, (num, n, 4)).copy()
    s = np.broadcast_to(graph.s, (num, n, 3))
    for ci, node, path, smp in channels:
        vals = _sample_channel(doc, smp, f"{label} channel {ci}", path, times)
        want = {"translation": 3, "rotation": 4, "scale": 3}[path]
        if vals.shape[1] != want:
            raise doc.error(f"accessor {smp.output} ({label} channel {ci} output) has "
                            f"{vals.shape[1]} components, {path} needs {want}")
        if path == "translation":
            t[:, node] = vals
        elif path == "rotation":
            r[:, node] = vals
        elif not np.allclose(vals, graph.s[node], rtol=1e-5, atol=1e-6):
            warnings.warn(f"{doc.path}: {label} channel {ci} animates the scale of "
                          f"{doc.node_name(node)}; animated scale is ignored", UserWarning,
                          stacklevel=3)
    local = trs_matrix(t, r, s)
    for i, m in graph.matrix.items():
        local[:, i] = m
    needed = set()
    for jn in node_of_joint:
        needed.add(int(jn))
        needed.update(graph.ancestors(int(jn)))
    subset = [i for i in graph.order if i in needed]
    world = graph.world(local, subset)[:, node_of_joint]  # (T, J, 4, 4)
    # Rest-relative world rotation of each joint, then local rotations along the skeleton.
    delta = polar_rotation(world[..., :3, :3] @ np.linalg.inv(bind[:, :3, :3]))
    parents = skel.parents
    local_rot = np.swapaxes(delta[:, parents], -1, -2) @ delta
    local_rot[:, 0] = delta[:, 0]
    pos = world[..., :3, 3]
    trans = np.einsum("tjba,tjb->tja", delta[:, parents], pos - pos[:, parents])
    trans[:, 0] = pos[:, 0]
    extent = max(float(np.abs(skel.rest_positions).max()), float(np.abs(pos).max()), 1e-12)
    moved = np.abs(trans[:, 1:] - skel.offsets[None, 1:]).max(initial=0.0) > 1e-5 * extent
    return Animation(skel, rot.matrix_to_quat(local_rot), pos[:, 0], fps=fps,
                     local_translations=trans if moved else None,
                     name=anim.name or f"{doc.path.stem}_{ai}")


# ============================================================================ writing
