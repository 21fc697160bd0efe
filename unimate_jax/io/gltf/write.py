"""Writing a `RiggedAsset` (and optionally one animation) as a new GLB / .gltf (`save_gltf`): one
node per joint, a skin whose inverse bind matrices match the rest pose, the mesh with
POSITION/JOINTS_0/WEIGHTS_0, and one LINEAR animation that standard viewers play."""
from __future__ import annotations

import base64
import os
import struct
from pathlib import Path

import numpy as np
import pygltflib

from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.fileio import atomic_write_bytes
from unimate_jax.io.asset import RiggedAsset
from unimate_jax.io.errors import GLTFError
from unimate_jax.io.gltf.document import COMPONENT

class _Blob:
    """Binary buffer builder: one bufferView + accessor per array, 4-byte aligned."""

    def __init__(self, gltf: pygltflib.GLTF2):
        self.gltf, self.data = gltf, bytearray()

    def add(self, arr: np.ndarray, type_: str, component: int, target: int | None = None,
            minmax: bool = False) -> int:
        arr = np.ascontiguousarray(arr, dtype=np.dtype(COMPONENT[component]).newbyteorder("<"))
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
    return glb_container(gltf.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8"),
                          data)


def glb_container(text: bytes, data: bytes) -> bytes:
    """GLB file from JSON text and the binary buffer (chunks padded to 4 bytes per the spec)."""
    text += b" " * (-len(text) % 4)
    data += b"\0" * (-len(data) % 4)
    total = 12 + 8 + len(text) + (8 + len(data) if data else 0)
    out = [b"glTF", struct.pack("<II", 2, total), struct.pack("<I", len(text)), b"JSON", text]
    if data:
        out += [struct.pack("<I", len(data)), b"BIN\0", data]
    return b"".join(out)
