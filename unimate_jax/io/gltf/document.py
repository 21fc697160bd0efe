"""The parsed glTF document: JSON + binary buffers, typed accessors, and the node graph.

`Document` reads a .gltf / .glb (embedded, external and data-URI buffers; sparse accessors;
normalised integer components) and reports problems as `GLTFError` naming the file;
`NodeGraph` holds the node hierarchy with rest (TRS or matrix) transforms and world matrices.
"""
from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from pathlib import Path

import numpy as np

from unimate_jax import rotations as rot
from unimate_jax.io.errors import GLTFError

COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
              5125: np.uint32, 5126: np.float32}
NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
# Compressed geometry leaves accessors without data: refuse instead of reading zeros.
UNSUPPORTED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                           "KHR_meshopt_compression"}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


# ============================================================================ reading
class JsonView:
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
            value = JsonView(value)
        elif isinstance(value, list):
            value = [JsonView(v) if isinstance(v, dict) else v for v in value]
        self._cache[key] = value
        return value


def split_glb(data: bytes) -> tuple[bytes, bytes | None]:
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


class Document:
    """A parsed glTF with buffer and accessor access that reports errors with the file name."""

    def __init__(self, path: Path):
        self.path = path
        try:
            data = path.read_bytes()
        except IsADirectoryError:
            raise GLTFError(f"{path}: is a directory, not a glTF/GLB file") from None
        try:
            text, self.blob = split_glb(data) if data[:4] == b"glTF" else (data, None)
            obj = json.loads(text.decode("utf-8"))
        except (ValueError, UnicodeDecodeError, struct.error) as e:
            raise GLTFError(f"{path}: not a valid glTF/GLB file ({e})") from None
        if not isinstance(obj, dict):
            raise GLTFError(f"{path}: not a valid glTF/GLB file (the JSON is not an object)")
        self.raw = obj  # the untouched JSON, for writers that keep the whole document
        self.gltf = JsonView(obj)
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
        if acc.componentType not in COMPONENT or acc.type not in WIDTH:
            raise self.error(f"{where} has unsupported componentType {acc.componentType} / "
                             f"type {acc.type!r}")
        dtype = np.dtype(COMPONENT[acc.componentType]).newbyteorder("<")
        width, count = WIDTH[acc.type], acc.count or 0
        out = np.zeros((count, width), dtype)
        if acc.bufferView is not None:
            out = self._read(acc.bufferView, acc.byteOffset or 0, dtype, count, width, where)
        if acc.sparse is not None and acc.sparse.count:
            sp = acc.sparse
            if sp.indices.componentType not in (5121, 5123, 5125):
                raise self.error(f"{where}: sparse indices must be unsigned integers")
            idx_type = np.dtype(COMPONENT[sp.indices.componentType]).newbyteorder("<")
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
            out = np.maximum(out.astype(np.float64) / NORMALIZE[acc.componentType], -1.0)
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


def trs_matrix(t, r_xyzw, s) -> np.ndarray:
    """(..., 4, 4) from translations (..., 3), glTF quaternions (..., 4) xyzw, scales (..., 3)."""
    t, r, s = np.asarray(t, float), np.asarray(r_xyzw, float), np.asarray(s, float)
    shape = np.broadcast_shapes(t.shape[:-1], r.shape[:-1], s.shape[:-1])
    m = np.zeros(shape + (4, 4))
    m[..., :3, :3] = rot.quat_to_matrix(np.roll(r, 1, axis=-1)) * s[..., None, :]
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def polar_rotation(a: np.ndarray) -> np.ndarray:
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


class NodeGraph:
    """Node hierarchy: parents, depth order, rest local TRS / matrices, rest world matrices."""

    def __init__(self, doc: Document):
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
        local = trs_matrix(self.t, self.r, self.s)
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
