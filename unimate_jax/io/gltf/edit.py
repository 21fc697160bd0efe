"""Editing the user's own glTF / GLB: `add_animation` hands the document back as GLB with one
more animation, placed first (the reading convention inverted onto the original node graph);
meshes, skins, materials, images and node names are kept, and the asset's own animations follow
ours (or are dropped with `replace=True`)."""
from __future__ import annotations

import json
import os
import urllib.parse
import warnings
from pathlib import Path

import numpy as np

from unimate_jax import kinematics
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.fileio import atomic_write_bytes
from unimate_jax.io.asset import RiggedAsset
from unimate_jax.io.errors import GLTFError
from unimate_jax.io.gltf.document import Document, NodeGraph, polar_rotation
from unimate_jax.io.gltf.read import read_document
from unimate_jax.io.gltf.write import glb_container

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".webp": "image/webp",
         ".ktx2": "image/ktx2"}


def add_animation(src_path: str | os.PathLike, out_path: str | os.PathLike, animation: Animation,
                  name: str = "unimate", replace: bool = False) -> str:
    """Writes the source glTF/GLB again as GLB with one more animation, the first one.

    The new animation is `animations[0]`: the one Blender's importer makes the armature's active
    action and glTF viewers play by default; the asset's own animations follow it unchanged
    (same accessors, same bytes), or are dropped with `replace=True` together with the accessors
    and bufferViews only they used (`_drop_animations`).
    Meshes, materials, textures, skins, inverse bind matrices, node names and rest TRS, scenes,
    extensions and extras are kept as they are. The new clip's keyframe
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
      name: animation name; `_2`, `_3`, ... is appended when a kept animation already uses it.
      replace: drop the source's own animations (default: keep them after the new one).
    Returns:
      The name the new animation was given.
    Raises:
      GLTFError on a non-.glb output, a skeleton mismatch, or a source `load_gltf` refuses.
    """
    src, out = Path(src_path), Path(out_path)
    if out.suffix.lower() != ".glb":
        raise GLTFError(f"{out}: add_animation writes GLB; give the output a .glb suffix")
    doc = Document(src)
    try:
        asset, graph, bind = read_document(doc, animation.fps, animations=False)
        gltf, blob = _with_animation(doc, graph, asset, bind, animation, name, replace)
    except GLTFError:
        raise
    except (TypeError, KeyError, IndexError, AttributeError, ValueError) as e:
        raise GLTFError(f"{src}: malformed glTF ({type(e).__name__}: {e})") from None
    text = json.dumps(gltf, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    atomic_write_bytes(out, glb_container(text, bytes(blob)))
    return gltf["animations"][0]["name"]


def _with_animation(doc: Document, graph: NodeGraph, asset: RiggedAsset, bind: np.ndarray,
                    animation: Animation, name: str, replace: bool = False) -> tuple[dict, bytearray]:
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
    if replace:
        blob = _drop_animations(gltf, blob)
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
    # First: Blender's importer activates animations[0] and viewers play it by default.
    anims.insert(0, {"name": final, "samplers": samplers, "channels": channels})
    gltf["buffers"][0]["byteLength"] = len(blob)
    return gltf, blob


def _joint_trs(doc: Document, graph: NodeGraph, joint_nodes: list[int], rest_s: np.ndarray,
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
        r = polar_rotation(local[:, :3, :3] / scale[k])
        trans[:, k] = local[:, :3, 3]
        quat[:, k] = rot.matrix_to_quat(r)
        written = np.zeros((t, 4, 4))
        written[:, :3, :3] = r * rest_s[k]
        written[:, :3, 3] = local[:, :3, 3]
        written[:, 3, 3] = 1.0
        world[i] = written if pw is None else pw @ written  # children follow what is written
    return trans, quat


def _decompose(doc: Document, node: int, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    q = rot.matrix_to_quat(polar_rotation(r))
    return m[:3, 3].copy(), np.roll(q, -1), s


def _merge_buffers(doc: Document, gltf: dict) -> bytearray:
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


# Extensions known to hold no accessor or bufferView indices: with only these in use, the
# accessors and views of dropped animations can be removed and the others renumbered safely.
_INDEX_FREE_EXTENSIONS = ("KHR_materials_", "KHR_texture_", "KHR_lights_punctual",
                          "KHR_mesh_quantization", "EXT_texture_webp", "EXT_texture_avif",
                          "KHR_xmp_json_ld")


def _drop_animations(gltf: dict, blob: bytearray) -> bytearray:
    """Removes every animation; returns the binary buffer without the data only they used.

    The accessors and bufferViews still referenced (mesh attributes, indices and morph targets,
    inverse bind matrices, sparse accessors, images) are kept in their order and renumbered,
    and the buffer is rebuilt from the kept views (each at its old offset modulo 8, so every
    accessor keeps its alignment). With an extension in use that may point at accessors or
    views (e.g. EXT_mesh_gpu_instancing), only the animations are removed: their data stays,
    unreferenced but valid.
    """
    gltf.pop("animations", None)
    used_ext = gltf.get("extensionsUsed") or []
    if any(not e.startswith(_INDEX_FREE_EXTENSIONS) for e in used_ext):
        return blob
    accessors, views = gltf.get("accessors") or [], gltf.get("bufferViews") or []
    prims = [p for m in gltf.get("meshes") or [] for p in m.get("primitives") or []]
    keep_acc = set()
    for prim in prims:
        keep_acc.update((prim.get("attributes") or {}).values())
        keep_acc.update(v for t in prim.get("targets") or [] for v in t.values())
        if prim.get("indices") is not None:
            keep_acc.add(prim["indices"])
    keep_acc.update(s["inverseBindMatrices"] for s in gltf.get("skins") or []
                    if s.get("inverseBindMatrices") is not None)
    acc_map = {old: new for new, old in enumerate(sorted(keep_acc))}
    keep_view = {img["bufferView"] for img in gltf.get("images") or [] if "bufferView" in img}
    for a in keep_acc:
        acc = accessors[a]
        sparse = acc.get("sparse") or {}
        keep_view.update(x["bufferView"] for x in (acc, sparse.get("indices") or {},
                                                    sparse.get("values") or {}) if "bufferView" in x)
    view_map = {old: new for new, old in enumerate(sorted(keep_view))}

    new_blob = bytearray()
    for old in sorted(keep_view):
        v = views[old]
        start = v.get("byteOffset", 0)
        new_blob.extend(b"\0" * ((start - len(new_blob)) % 8))
        v["byteOffset"] = len(new_blob)
        new_blob.extend(blob[start:start + v["byteLength"]])
    gltf["bufferViews"] = [views[i] for i in sorted(keep_view)]
    gltf["accessors"] = [accessors[i] for i in sorted(keep_acc)]
    for acc in gltf["accessors"]:
        sparse = acc.get("sparse") or {}
        for x in (acc, sparse.get("indices") or {}, sparse.get("values") or {}):
            if "bufferView" in x:
                x["bufferView"] = view_map[x["bufferView"]]
    for img in gltf.get("images") or []:
        if "bufferView" in img:
            img["bufferView"] = view_map[img["bufferView"]]
    for prim in prims:
        attrs = prim.get("attributes") or {}
        for key in attrs:
            attrs[key] = acc_map[attrs[key]]
        for t in prim.get("targets") or []:
            for key in t:
                t[key] = acc_map[t[key]]
        if prim.get("indices") is not None:
            prim["indices"] = acc_map[prim["indices"]]
    for skin in gltf.get("skins") or []:
        if skin.get("inverseBindMatrices") is not None:
            skin["inverseBindMatrices"] = acc_map[skin["inverseBindMatrices"]]
    return new_blob


def _embed_images(doc: Document, gltf: dict, add_view) -> None:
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
