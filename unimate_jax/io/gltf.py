"""glTF 2.0 / GLB reader and writer for skinned, animated assets (`RiggedAsset`).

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

Writing: `save_gltf` produces a GLB (or a .gltf with an embedded buffer) that standard viewers
play: one node per joint, a skin whose inverse bind matrices match the rest pose, the mesh with
POSITION/JOINTS_0/WEIGHTS_0, and one LINEAR animation. `add_animation` instead hands the user's
own file back as GLB with one more animation (the convention above inverted onto the original
node graph; everything else in the document is kept).
"""
from __future__ import annotations

import base64
import json
import os
import struct
import urllib.parse
import warnings
from pathlib import Path

import numpy as np
import pygltflib

from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.fileio import atomic_write_bytes
from unimate_jax.io.asset import RiggedAsset
from unimate_jax.io.errors import GLTFError
from unimate_jax.skeleton import Skeleton

_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
              5125: np.uint32, 5126: np.float32}
_NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
# Compressed geometry leaves accessors without data: refuse instead of reading zeros.
_UNSUPPORTED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                           "KHR_meshopt_compression"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


# ============================================================================ reading
class _Json:
    """Read-only attribute view of glTF JSON (missing properties read as None).

    pygltflib's dataclass decoding costs ~1 ms per JSON object (seconds for large assets), so
    reading uses the plain `json` module; pygltflib is used for writing only.
    """

    __slots__ = ("_d", "_cache")

    def __init__(self, d: dict):
        self._d, self._cache = d, {}

    def __getattr__(self, key):
        if key in self._cache:
            return self._cache[key]
        value = self._d.get(key)
        if isinstance(value, dict):
            value = _Json(value)
        elif isinstance(value, list):
            value = [_Json(v) if isinstance(v, dict) else v for v in value]
        self._cache[key] = value
        return value


def _split_glb(data: bytes) -> tuple[bytes, bytes | None]:
    """(JSON chunk, BIN chunk or None) of a GLB container."""
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise ValueError(f"GLB version {version}, expected 2")
    if length > len(data):
        raise ValueError(f"GLB header says {length} bytes, the file has {len(data)}")
    pos, text, blob = 12, None, None
    while pos + 8 <= length:
        size, kind = struct.unpack_from("<I4s", data, pos)
        if pos + 8 + size > length:
            raise ValueError(f"GLB chunk at byte {pos} runs past the end of the file")
        chunk = data[pos + 8:pos + 8 + size]
        if kind == b"JSON" and text is None:
            text = chunk
        elif kind == b"BIN\0" and blob is None:
            blob = chunk
        pos += 8 + size
    if text is None:
        raise ValueError("GLB without a JSON chunk")
    return text, blob


class _Document:
    """A parsed glTF with buffer and accessor access that reports errors with the file name."""

    def __init__(self, path: Path):
        self.path = path
        try:
            data = path.read_bytes()
        except IsADirectoryError:
            raise GLTFError(f"{path}: is a directory, not a glTF/GLB file") from None
        try:
            text, self.blob = _split_glb(data) if data[:4] == b"glTF" else (data, None)
            obj = json.loads(text.decode("utf-8"))
        except (ValueError, UnicodeDecodeError, struct.error) as e:
            raise GLTFError(f"{path}: not a valid glTF/GLB file ({e})") from None
        if not isinstance(obj, dict):
            raise GLTFError(f"{path}: not a valid glTF/GLB file (the JSON is not an object)")
        self.raw = obj  # the untouched JSON, for writers that keep the whole document
        self.gltf = _Json(obj)
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, np.ndarray] = {}

    def error(self, msg: str) -> GLTFError:
        return GLTFError(f"{self.path}: {msg}")

    def node_name(self, i: int) -> str:
        name = self.gltf.nodes[i].name
        return f"node {i} ({name!r})" if name else f"node {i}"

    def buffer(self, i: int) -> bytes:
        if i in self._buffers:
            return self._buffers[i]
        buffers = self.gltf.buffers or []
        if not 0 <= i < len(buffers):
            raise self.error(f"buffer {i} does not exist ({len(buffers)} buffers)")
        buf = buffers[i]
        uri = buf.uri
        if uri is None:
            data = self.blob
            if data is None:
                raise self.error(f"buffer {i} has no uri and the file has no GLB binary chunk")
        elif uri.startswith("data:"):
            try:
                data = base64.b64decode(uri.split(",", 1)[1])
            except (ValueError, IndexError):  # binascii.Error is a ValueError; no "," -> IndexError
                raise self.error(f"buffer {i} has an undecodable data URI") from None
        else:
            file = self.path.parent / urllib.parse.unquote(uri)
            if not file.is_file():
                raise self.error(f"buffer {i} refers to missing file {uri!r}")
            data = file.read_bytes()
        if buf.byteLength is not None and len(data) < buf.byteLength:
            raise self.error(f"buffer {i} has {len(data)} bytes, byteLength says {buf.byteLength}")
        self._buffers[i] = data
        return data

    def _view(self, v: int, where: str) -> tuple[bytes, int, int, int | None]:
        views = self.gltf.bufferViews or []
        if not 0 <= v < len(views):
            raise self.error(f"{where} refers to missing bufferView {v}")
        view = views[v]
        data = self.buffer(view.buffer)
        start = view.byteOffset or 0
        if start + view.byteLength > len(data):
            raise self.error(f"bufferView {v} reads past the end of buffer {view.buffer}")
        return data, start, view.byteLength, view.byteStride

    def accessor(self, a: int, what: str = "") -> np.ndarray:
        """(count, width) array (float64 for floats and normalised integers, int64 otherwise)."""
        if a in self._accessors:
            return self._accessors[a]
        accessors = self.gltf.accessors or []
        where = f"accessor {a}" + (f" ({what})" if what else "")
        if a is None or not 0 <= a < len(accessors):
            raise self.error(f"{where} does not exist ({len(accessors)} accessors)")
        acc = accessors[a]
        if acc.componentType not in _COMPONENT or acc.type not in _WIDTH:
            raise self.error(f"{where} has unsupported componentType {acc.componentType} / "
                             f"type {acc.type!r}")
        dtype = np.dtype(_COMPONENT[acc.componentType]).newbyteorder("<")
        width, count = _WIDTH[acc.type], acc.count or 0
        out = np.zeros((count, width), dtype)
        if acc.bufferView is not None:
            out = self._read(acc.bufferView, acc.byteOffset or 0, dtype, count, width, where)
        if acc.sparse is not None and acc.sparse.count:
            sp = acc.sparse
            if sp.indices.componentType not in (5121, 5123, 5125):
                raise self.error(f"{where}: sparse indices must be unsigned integers")
            idx_type = np.dtype(_COMPONENT[sp.indices.componentType]).newbyteorder("<")
            idx = self._read(sp.indices.bufferView, sp.indices.byteOffset or 0, idx_type,
                             sp.count, 1, where)[:, 0].astype(np.int64)
            vals = self._read(sp.values.bufferView, sp.values.byteOffset or 0, dtype,
                              sp.count, width, where)
            if idx.size and (idx.min() < 0 or idx.max() >= count):
                raise self.error(f"{where}: sparse index outside [0, {count})")
            out = out.copy()
            out[idx] = vals
        if dtype.kind == "f":
            out = out.astype(np.float64)
            if not np.isfinite(out).all():
                raise self.error(f"{where} contains NaN or inf values")
        elif acc.normalized:
            out = np.maximum(out.astype(np.float64) / _NORMALIZE[acc.componentType], -1.0)
        else:
            out = out.astype(np.int64)
        self._accessors[a] = out
        return out

    def _read(self, v: int, offset: int, dtype, count: int, width: int, where: str) -> np.ndarray:
        data, start, length, stride = self._view(v, where)
        elem = dtype.itemsize * width
        stride = stride or elem
        if count and offset + stride * (count - 1) + elem > length:
            raise self.error(f"{where} reads past the end of bufferView {v}")
        if count == 0:
            return np.zeros((0, width), dtype)
        raw = np.frombuffer(data, np.uint8, count=stride * (count - 1) + elem, offset=start + offset)
        if stride == elem:
            return raw.view(dtype).reshape(count, width).copy()
        rows = np.lib.stride_tricks.as_strided(raw, (count, elem), (stride, 1))
        return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def _trs_matrix(t, r_xyzw, s) -> np.ndarray:
    """(..., 4, 4) from translations (..., 3), glTF quaternions (..., 4) xyzw, scales (..., 3)."""
    t, r, s = np.asarray(t, float), np.asarray(r_xyzw, float), np.asarray(s, float)
    shape = np.broadcast_shapes(t.shape[:-1], r.shape[:-1], s.shape[:-1])
    m = np.zeros(shape + (4, 4))
    m[..., :3, :3] = rot.quat_to_matrix(np.roll(r, 1, axis=-1)) * s[..., None, :]
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def _polar_rotation(a: np.ndarray) -> np.ndarray:
    """Nearest rotation (..., 3, 3) to linear maps (..., 3, 3) (polar decomposition via SVD)."""
    out = np.array(a, dtype=np.float64)
    gram = np.swapaxes(out, -1, -2) @ out
    # Only matrices that are not already orthonormal (float32 noise, scale) pay for the SVD.
    bad = np.abs(gram - np.eye(3)).max(axis=(-1, -2)) > 1e-12
    bad |= np.linalg.det(out) <= 0
    if bad.any():
        u, _, vt = np.linalg.svd(out[bad])
        d = np.sign(np.linalg.det(u @ vt))
        u[..., :, 2] *= d[..., None]
        out[bad] = u @ vt
    return out


class _Graph:
    """Node hierarchy: parents, depth order, rest local TRS / matrices, rest world matrices."""

    def __init__(self, doc: _Document):
        nodes = doc.gltf.nodes or []
        n = len(nodes)
        self.n = n
        parent = np.full(n, -1, np.int64)
        for i, node in enumerate(nodes):
            for c in node.children or []:
                if not 0 <= c < n:
                    raise doc.error(f"{doc.node_name(i)} has child {c}, but there are {n} nodes")
                if c == i:
                    raise doc.error(f"joint hierarchy cycle: {doc.node_name(i)} is its own child")
                if parent[c] >= 0:
                    raise doc.error(f"{doc.node_name(c)} has two parents "
                                    f"({doc.node_name(int(parent[c]))} and {doc.node_name(i)})")
                parent[c] = i
        self.parent = parent
        depth = np.full(n, -1, np.int64)
        order = [i for i in range(n) if parent[i] < 0]
        for i in order:
            depth[i] = 0
        k = 0
        while k < len(order):
            i = order[k]
            k += 1
            for c in nodes[i].children or []:
                depth[c] = depth[i] + 1
                order.append(c)
        if len(order) != n:
            bad = min(set(range(n)) - set(order))
            raise doc.error(f"joint hierarchy cycle through {doc.node_name(bad)}")
        self.order = np.asarray(order, np.int64)  # parents before children
        self.depth = depth
        self.t = np.zeros((n, 3))
        self.r = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))  # xyzw
        self.s = np.ones((n, 3))
        self.matrix: dict[int, np.ndarray] = {}
        for i, node in enumerate(nodes):
            vals = [node.translation, node.rotation, node.scale, node.matrix]
            for v in vals:
                if v is not None and not np.all(np.isfinite(np.asarray(v, float))):
                    raise doc.error(f"{doc.node_name(i)} has NaN or inf in its transform")
            if node.matrix is not None and not np.allclose(node.matrix, np.eye(4).reshape(-1)):
                self.matrix[i] = np.asarray(node.matrix, float).reshape(4, 4).T  # column-major
            if node.translation is not None:
                self.t[i] = node.translation
            if node.rotation is not None:
                q = np.asarray(node.rotation, float)
                self.r[i] = q / max(np.linalg.norm(q), 1e-30)
            if node.scale is not None:
                self.s[i] = node.scale
        local = _trs_matrix(self.t, self.r, self.s)
        for i, m in self.matrix.items():
            local[i] = m
        self.local_rest = local
        self.world_rest = self.world(local[None])[0]

    def world(self, local: np.ndarray, subset=None) -> np.ndarray:
        """(T, N, 4, 4) world matrices from (T, N, 4, 4) local ones (only `subset` if given)."""
        world = np.empty_like(local)
        for i in self.order if subset is None else subset:
            p = self.parent[i]
            world[:, i] = local[:, i] if p < 0 else world[:, p] @ local[:, i]
        return world

    def ancestors(self, i: int) -> list[int]:
        out = []
        while self.parent[i] >= 0:
            i = int(self.parent[i])
            out.append(i)
        return out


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
    doc = _Document(path)
    try:
        return _load(doc, fps)[0]
    except GLTFError:
        raise
    except (TypeError, KeyError, IndexError, AttributeError, ValueError) as e:
        # Properties of the wrong JSON type (a string where an index belongs, ...).
        raise GLTFError(f"{path}: malformed glTF ({type(e).__name__}: {e})") from None


def skin_joint_count(path) -> int:
    """Distinct joint nodes over all skins of a glTF/GLB, before `load_gltf` keeps one tree
    (curation reports how many it dropped). Reads only the JSON; raises GLTFError / OSError."""
    doc = _Document(Path(path))
    try:
        return len({int(j) for s in (doc.raw.get("skins") or []) for j in (s.get("joints") or [])})
    except (TypeError, ValueError, AttributeError) as e:
        raise doc.error(f"malformed skins ({type(e).__name__}: {e})") from None


def _load(doc: _Document, fps: float, animations: bool = True) -> tuple[RiggedAsset, "_Graph", np.ndarray]:
    """(asset, node graph, (J, 4, 4) bind world matrices of the skeleton's joints).

    `animations=False` skips sampling the clips (writers need only the rig).
    """
    path, gltf = doc.path, doc.gltf
    if not (np.isfinite(fps) and fps > 0):
        raise doc.error(f"fps must be positive, got {fps}")
    unsupported = sorted(set(gltf.extensionsRequired or []) & _UNSUPPORTED_EXTENSIONS)
    if unsupported:
        raise doc.error(f"requires unsupported extension {unsupported[0]} (decompress the file "
                        "first, e.g. with gltf-transform)")
    graph = _Graph(doc)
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


def _read_primitive(doc: _Document, prim, where: str, skin_joints: np.ndarray):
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


def _sample_channel(doc: _Document, sampler, label: str, path: str, times: np.ndarray) -> np.ndarray:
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


def _sample_animation(doc: _Document, graph: _Graph, ai: int, anim, fps: float, skel: Skeleton,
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
    local = _trs_matrix(t, r, s)
    for i, m in graph.matrix.items():
        local[:, i] = m
    needed = set()
    for jn in node_of_joint:
        needed.add(int(jn))
        needed.update(graph.ancestors(int(jn)))
    subset = [i for i in graph.order if i in needed]
    world = graph.world(local, subset)[:, node_of_joint]  # (T, J, 4, 4)
    # Rest-relative world rotation of each joint, then local rotations along the skeleton.
    delta = _polar_rotation(world[..., :3, :3] @ np.linalg.inv(bind[:, :3, :3]))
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
_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".webp": "image/webp",
         ".ktx2": "image/ktx2"}


def add_animation(src_path: str | os.PathLike, out_path: str | os.PathLike, animation: Animation,
                  name: str = "unimate") -> str:
    """Writes the source glTF/GLB again as GLB with one more animation; nothing else changes.

    Meshes, materials, textures, skins, inverse bind matrices, node names and rest TRS, scenes,
    extensions, extras and existing animations are kept as they are. The new clip's keyframe
    times and outputs are appended to the binary buffer (external and data-URI buffers of a
    .gltf are merged into the GLB's one buffer, and external image files are embedded, so the
    output is self-contained). The new animation drives the joint nodes of the skeleton that
    `load_gltf(src_path)` returns, with one LINEAR rotation and one LINEAR translation channel per
    joint (rest scales are kept); other nodes, including joints of dropped trees, stay at rest.
    A joint node stored as a `matrix` is rewritten as the equivalent TRS (glTF animates TRS only).

    Inverts the loader's convention: joint j's glTF world matrix becomes `[D_j A_bind_j | p_j]`
    (D_j, p_j: the clip's FK world rotation and position), so `load_gltf(out)` reads the clip back
    and a viewer's skinning `G_j(t) IBM_j` equals `RiggedAsset.skinning_matrices`. When the
    inverse bind matrices live in a mesh space that is not the world (assimp/FBX exports bind
    in the mesh node's space, `G_j(rest) IBM_j = M` != identity), the world matrices are
    `M [D_j A_bind_j | p_j]` so the posed mesh sits where the rest mesh does (and `load_gltf`
    then reads the clip in that world space, like the file's other clips).

    Args:
      src_path: .glb or .gltf file (the document `load_gltf` reads).
      out_path: output path; must end in .glb (may equal `src_path`).
      animation: clip on `load_gltf(src_path).skeleton` (same joints, same BFS order), in the
        loader's rest-relative convention.
      name: animation name; `_2`, `_3`, ... is appended when the source already uses it.
    Returns:
      The name the new animation was given.
    Raises:
      GLTFError on a non-.glb output, a skeleton mismatch, or a source `load_gltf` refuses.
    """
    src, out = Path(src_path), Path(out_path)
    if out.suffix.lower() != ".glb":
        raise GLTFError(f"{out}: add_animation writes GLB; give the output a .glb suffix")
    doc = _Document(src)
    try:
        asset, graph, bind = _load(doc, animation.fps, animations=False)
        gltf, blob = _with_animation(doc, graph, asset, bind, animation, name)
    except GLTFError:
        raise
    except (TypeError, KeyError, IndexError, AttributeError, ValueError) as e:
        raise GLTFError(f"{src}: malformed glTF ({type(e).__name__}: {e})") from None
    text = json.dumps(gltf, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    atomic_write_bytes(out, _glb_container(text, bytes(blob)))
    return gltf["animations"][-1]["name"]


def _with_animation(doc: _Document, graph: "_Graph", asset: RiggedAsset, bind: np.ndarray,
                    animation: Animation, name: str) -> tuple[dict, bytearray]:
    """(new JSON, new binary buffer) of `add_animation`."""
    skel = asset.skeleton
    got = animation.skeleton
    if got.num_joints != skel.num_joints or not np.array_equal(got.parents, skel.parents):
        raise doc.error(f"the animation's skeleton ({got.num_joints} joints) is not the asset's "
                        f"({skel.num_joints} joints in BFS order)")
    if got.names != skel.names:
        k = next(i for i, (a, b) in enumerate(zip(got.names, skel.names)) if a != b)
        raise doc.error(f"the animation's joint {k} is {got.names[k]!r}, the asset's {skel.names[k]!r}")
    if animation.num_frames == 0:
        raise doc.error("the animation has no frames")
    gltf = json.loads(json.dumps(doc.raw))  # deep copy: doc.raw stays the source
    nodes = gltf["nodes"]
    joint_nodes = [int(n) for n in asset.joint_nodes]

    # Rest TRS of the joint nodes; matrix nodes become TRS (only TRS can be animated).
    rest_s = graph.s[joint_nodes].copy()
    for k, n in enumerate(joint_nodes):
        if n in graph.matrix:
            t, q, sc = _decompose(doc, n, graph.matrix[n])
            del nodes[n]["matrix"]
            nodes[n].update(translation=t.tolist(), rotation=q.tolist(), scale=sc.tolist())
            rest_s[k] = sc
    # Mesh (bind) space -> world: identity when the inverse bind matrices invert the joints'
    # rest world matrices; else (assimp/FBX meshes bound in the mesh node's own space) the rest
    # mesh's placement, taken at the joint deforming most vertices.
    k = int(np.argmax(asset.joint_weights()))
    mesh_to_world = graph.world_rest[joint_nodes[k]] @ np.linalg.inv(bind[k])
    trans, quat = _joint_trs(doc, graph, joint_nodes, rest_s, mesh_to_world, bind, animation)
    # Sign continuity over time: q and -q are one rotation, and viewers slerp between keys.
    dots = np.sum(quat[1:] * quat[:-1], axis=-1)
    quat[1:] *= np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)[..., None]

    blob = _merge_buffers(doc, gltf)
    views = gltf.setdefault("bufferViews", [])
    accessors = gltf.setdefault("accessors", [])

    def add_view(data: bytes) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob.extend(data)
        return len(views) - 1

    def add_accessor(arr: np.ndarray, type_: str, minmax: bool = False) -> int:
        arr = np.ascontiguousarray(arr, "<f4")
        acc = {"bufferView": add_view(arr.tobytes()), "componentType": 5126,
               "count": int(arr.shape[0]), "type": type_}
        if minmax:
            flat = arr.reshape(arr.shape[0], -1)
            acc["min"], acc["max"] = flat.min(0).tolist(), flat.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    _embed_images(doc, gltf, add_view)
    times = add_accessor(np.arange(animation.num_frames)[:, None] / animation.fps, "SCALAR",
                         minmax=True)
    samplers, channels = [], []
    for k, n in enumerate(joint_nodes):
        for path, values, type_ in (("rotation", np.roll(quat[:, k], -1, axis=-1), "VEC4"),
                                    ("translation", trans[:, k], "VEC3")):
            samplers.append({"input": times, "output": add_accessor(values, type_),
                             "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": n, "path": path}})
    anims = gltf.setdefault("animations", [])
    taken = {a.get("name") for a in anims}
    final, i = name, 2
    while final in taken:
        final, i = f"{name}_{i}", i + 1
    anims.append({"name": final, "samplers": samplers, "channels": channels})
    gltf["buffers"][0]["byteLength"] = len(blob)
    return gltf, blob


def _joint_trs(doc: _Document, graph: "_Graph", joint_nodes: list[int], rest_s: np.ndarray,
               mesh_to_world: np.ndarray, bind: np.ndarray,
               animation: Animation) -> tuple[np.ndarray, np.ndarray]:
    """((T, J, 3) local translations, (T, J, 4) wxyz rotations) of the joint nodes.

    Joint j's world matrix is aimed at `mesh_to_world @ [D_j A_bind_j | p_j]` (D_j, p_j: FK world
    rotation and position of `animation`: the loader's convention inverted); its local transform
    is `inverse(actual parent world) @ target`, decomposed with the node's rest scale `rest_s[j]`
    kept. Nodes above and between joints keep their rest local transform. World translations are
    exact; the linear part is exact up to a uniform scale the hierarchy imposes (e.g. a scaled
    Armature node), which the loader's polar decomposition removes again.
    """
    from unimate_jax import kinematics

    d, p = kinematics.world_transforms(animation)
    t, j = p.shape[:2]
    target = np.zeros((t, j, 4, 4))
    target[..., :3, :3] = d @ bind[None, :, :3, :3]
    target[..., :3, 3] = p
    target[..., 3, 3] = 1.0
    target = mesh_to_world @ target
    joint_of = {n: k for k, n in enumerate(joint_nodes)}
    needed = set(joint_nodes)
    for n in joint_nodes:
        needed.update(graph.ancestors(n))
    scale = np.where(rest_s == 0, 1.0, rest_s)
    world: dict[int, np.ndarray] = {}
    trans, quat = np.empty((t, j, 3)), np.empty((t, j, 4))
    for i in graph.order:  # parents before children
        i = int(i)
        if i not in needed:
            continue
        pw = world.get(int(graph.parent[i]))
        k = joint_of.get(i)
        if k is None:
            rest = graph.local_rest[i]
            world[i] = np.broadcast_to(rest, (t, 4, 4)) if pw is None else pw @ rest
            continue
        if pw is None:
            local = target[:, k]
        else:
            try:
                local = np.linalg.solve(pw, target[:, k])  # inverse(parent world) @ target
            except np.linalg.LinAlgError:
                raise doc.error(f"{doc.node_name(int(graph.parent[i]))} has a singular world "
                                f"transform (zero scale?), so {doc.node_name(i)} cannot be posed") from None
        # glTF local linear part = R diag(s): dividing the columns by the rest scale leaves R.
        r = _polar_rotation(local[:, :3, :3] / scale[k])
        trans[:, k] = local[:, :3, 3]
        quat[:, k] = rot.matrix_to_quat(r)
        written = np.zeros((t, 4, 4))
        written[:, :3, :3] = r * rest_s[k]
        written[:, :3, 3] = local[:, :3, 3]
        written[:, 3, 3] = 1.0
        world[i] = written if pw is None else pw @ written  # children follow what is written
    return trans, quat


def _decompose(doc: _Document, node: int, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(translation, quaternion xyzw, scale) of a node matrix; refuses shear and projection."""
    lin = m[:3, :3]
    s = np.linalg.norm(lin, axis=0)
    if np.any(s <= 1e-12):
        raise doc.error(f"{doc.node_name(node)} has a matrix with zero scale")
    r = lin / s
    if np.linalg.det(r) < 0:  # a mirror: put it in the scale
        s[0], r[:, 0] = -s[0], -r[:, 0]
    if (not np.allclose(r.T @ r, np.eye(3), atol=1e-5)
            or not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9)):
        raise doc.error(f"{doc.node_name(node)} has a sheared or projective matrix, which glTF "
                        "cannot animate (only TRS nodes take animation channels)")
    q = rot.matrix_to_quat(_polar_rotation(r))
    return m[:3, 3].copy(), np.roll(q, -1), s


def _merge_buffers(doc: _Document, gltf: dict) -> bytearray:
    """Concatenates every buffer into buffer 0 (GLB's BIN chunk), rewriting the bufferViews.

    A GLB with only its BIN chunk keeps every offset; external / data-URI buffers are read and
    placed at 8-byte-aligned bases, so every view keeps its alignment.
    """
    buffers = gltf.get("buffers") or []
    blob, base = bytearray(), []
    for i, buf in enumerate(buffers):
        if buf.get("uri") is None and (i != 0 or doc.blob is None):
            raise doc.error(f"buffer {i} has no uri and is not the GLB binary chunk "
                            "(EXT_meshopt_compression fallback buffers are not supported)")
        data = doc.buffer(i)
        blob.extend(b"\0" * (-len(blob) % 8))
        base.append(len(blob))
        blob.extend(data[:buf.get("byteLength", len(data))])
    if len(buffers) > 1 or (buffers and buffers[0].get("uri") is not None):
        for v in gltf.get("bufferViews") or []:
            b = v.get("buffer", 0)
            if base[b]:
                v["byteOffset"] = v.get("byteOffset", 0) + base[b]
            v["buffer"] = 0
    first = dict(buffers[0]) if buffers else {}
    first.pop("uri", None)
    gltf["buffers"] = [first]
    return blob


def _embed_images(doc: _Document, gltf: dict, add_view) -> None:
    """Moves images stored as files next to the source into the buffer (the GLB may go elsewhere)."""
    for ii, img in enumerate(gltf.get("images") or []):
        uri = img.get("uri")
        if uri is None or uri.startswith("data:") or "://" in uri:
            continue  # already in a bufferView, inline, or remote: valid in any folder
        file = doc.path.parent / urllib.parse.unquote(uri)
        mime = img.get("mimeType") or _MIME.get(file.suffix.lower())
        if not file.is_file() or mime is None:
            why = "the file is missing" if not file.is_file() else "unknown image type"
            warnings.warn(f"{doc.path}: image {ii} ({uri!r}) is kept as a file reference ({why})",
                          UserWarning, stacklevel=4)
            continue
        del img["uri"]
        img["bufferView"] = add_view(file.read_bytes())
        img["mimeType"] = mime


class _Blob:
    """Binary buffer builder: one bufferView + accessor per array, 4-byte aligned."""

    def __init__(self, gltf: pygltflib.GLTF2):
        self.gltf, self.data = gltf, bytearray()

    def add(self, arr: np.ndarray, type_: str, component: int, target: int | None = None,
            minmax: bool = False) -> int:
        arr = np.ascontiguousarray(arr, dtype=np.dtype(_COMPONENT[component]).newbyteorder("<"))
        self.data += b"\0" * (-len(self.data) % 4)
        view = pygltflib.BufferView(buffer=0, byteOffset=len(self.data), byteLength=arr.nbytes,
                                    target=target)
        self.data += arr.tobytes()
        self.gltf.bufferViews.append(view)
        count = arr.shape[0]
        acc = pygltflib.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component,
                                 count=count, type=type_)
        if minmax and count:
            flat = arr.reshape(count, -1)
            acc.min = [float(x) for x in flat.min(0)]
            acc.max = [float(x) for x in flat.max(0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def save_gltf(path: str | os.PathLike, asset: RiggedAsset, animation: Animation | None = None) -> None:
    """Writes a skinned asset (and optionally one animation) as GLB, or .gltf with embedded data.

    Joint nodes carry the first frame's pose (translation = offset, or the frame's local
    translation; rotation = the frame's rotation, identity without animation); inverse bind
    matrices describe the rest pose (identity rotations at `skeleton.rest_positions`).
    The write is atomic (temp file in the same folder + os.replace).
    """
    path = Path(path)
    skel = asset.skeleton
    j = skel.num_joints
    if j > 65535:
        raise GLTFError(f"{path}: {j} joints do not fit unsigned-short JOINTS_0")
    if animation is not None and animation.skeleton.num_joints != j:
        raise GLTFError(f"{path}: animation has {animation.skeleton.num_joints} joints, "
                        f"the asset {j}")
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator="unimate-jax"),
                           bufferViews=[], accessors=[], nodes=[], meshes=[], skins=[],
                           animations=[], scenes=[], scene=0)
    blob = _Blob(gltf)
    if animation is not None:
        trans0, rot0 = animation.translations()[0], animation.rotations[0]
    else:
        trans0, rot0 = skel.offsets, np.tile([1.0, 0, 0, 0], (j, 1))
    for k in range(j):
        q = rot.quat_normalize(rot0[k])
        gltf.nodes.append(pygltflib.Node(
            name=skel.names[k], translation=[float(x) for x in trans0[k]],
            rotation=[float(q[1]), float(q[2]), float(q[3]), float(q[0])],
            children=[int(c) for c in skel.children(k)] or []))
    ibm = np.tile(np.eye(4), (j, 1, 1))
    ibm[:, :3, 3] = -skel.rest_positions
    ibm_acc = blob.add(ibm.transpose(0, 2, 1).reshape(j, 16), "MAT4", 5126)
    gltf.skins.append(pygltflib.Skin(name="skeleton", joints=list(range(j)),
                                     inverseBindMatrices=ibm_acc, skeleton=0))
    scene_nodes = [0]
    if asset.num_vertices:
        w = asset.weights.astype(np.float64)
        sums = w.sum(1, keepdims=True)
        jt = asset.joints.copy()
        unskinned = sums[:, 0] <= 0
        w = np.where(sums > 0, w / np.where(sums > 0, sums, 1.0), 0.0)
        w[unskinned] = [1.0, 0.0, 0.0, 0.0]  # glTF needs weights summing to one: bind to joint[0]
        attrs = pygltflib.Attributes(
            POSITION=blob.add(asset.vertices, "VEC3", 5126, 34962, minmax=True),
            JOINTS_0=blob.add(jt, "VEC4", 5123, 34962),
            WEIGHTS_0=blob.add(w, "VEC4", 5126, 34962))
        prim = pygltflib.Primitive(attributes=attrs, mode=4)
        if asset.faces.size:
            prim.indices = blob.add(asset.faces.reshape(-1, 1), "SCALAR", 5125, 34963)
        gltf.meshes.append(pygltflib.Mesh(name=asset.name or "mesh", primitives=[prim]))
        gltf.nodes.append(pygltflib.Node(name=asset.name or "mesh", mesh=0, skin=0))
        scene_nodes.append(j)
    gltf.scenes.append(pygltflib.Scene(nodes=scene_nodes))
    if animation is not None and animation.num_frames:
        times = blob.add(np.arange(animation.num_frames)[:, None] / animation.fps, "SCALAR", 5126,
                         minmax=True)
        samplers, channels = [], []

        def channel(node: int, path_: str, values: np.ndarray, type_: str):
            samplers.append(pygltflib.AnimationSampler(input=times, output=blob.add(values, type_, 5126),
                                                       interpolation="LINEAR"))
            channels.append(pygltflib.AnimationChannel(
                sampler=len(samplers) - 1, target=pygltflib.AnimationChannelTarget(node=node, path=path_)))

        trans = animation.translations()
        channel(0, "translation", trans[:, 0], "VEC3")
        if animation.local_translations is not None:
            for k in range(1, j):
                channel(k, "translation", trans[:, k], "VEC3")
        quats = rot.quat_normalize(animation.rotations)
        for k in range(j):
            channel(k, "rotation", np.roll(quats[:, k], -1, axis=-1), "VEC4")
        gltf.animations.append(pygltflib.Animation(name=animation.name or "animation",
                                                   samplers=samplers, channels=channels))
    data = bytes(blob.data)
    if path.suffix.lower() == ".gltf":
        uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        gltf.buffers = [pygltflib.Buffer(byteLength=len(data), uri=uri)]
        payload = gltf.gltf_to_json().encode("utf-8")
    else:
        gltf.buffers = [pygltflib.Buffer(byteLength=len(data))]
        payload = _glb_bytes(gltf, data)
    atomic_write_bytes(path, payload)


def _glb_bytes(gltf: pygltflib.GLTF2, data: bytes) -> bytes:
    return _glb_container(gltf.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8"),
                          data)


def _glb_container(text: bytes, data: bytes) -> bytes:
    """GLB file from JSON text and the binary buffer (chunks padded to 4 bytes per the spec)."""
    text += b" " * (-len(text) % 4)
    data += b"\0" * (-len(data) % 4)
    total = 12 + 8 + len(text) + (8 + len(data) if data else 0)
    out = [b"glTF", struct.pack("<II", 2, total), struct.pack("<I", len(text)), b"JSON", text]
    if data:
        out += [struct.pack("<I", len(data)), b"BIN\0", data]
    return b"".join(out)


