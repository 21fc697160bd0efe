"""A skinned mesh for any skeleton: tapered capsules around the bones, smooth 4-influence weights.

`skin_rig` gives procedural rigs (the zoo) a body so previews and glTF exports show a character
instead of a stick figure, and `make_demo_asset` builds the bundled `assets/demo_quadruped.glb`.

Geometry: every bone (parent -> child, and leaf -> End Site) is a closed capsule whose radius
tapers from the parent joint's radius to the child's; the root gets a sphere. A joint's radius
grows with the bone length it carries (its subtree: a pelvis is thicker than a toe) and with the
bones next to it, children keep at least 45% of their parent's, End Site capsules (heads,
snouts, toes) are at least 30% as thick as long, and everything is clamped to a fraction of the
rig's size. Capsules overlap at the joints; each is closed with outward-facing triangles.

Weights: the bone parent -> child is moved by the parent joint; near its ends a vertex blends
smoothly (smoothstep, at most 50/50 at the joint itself) with the joint above (the parent
bone's owner) and the child joint, so the skin bends across a joint instead of tearing.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from unimate_jax.data import zoo
from unimate_jax.errors import UnimateError
from unimate_jax.io.asset import RiggedAsset
from unimate_jax.io.gltf import save_gltf
from unimate_jax.skeleton import Skeleton

DEMO_SEED = 9  # fox-like: long low body, five-joint tail, two-joint neck (28 joints)
_BLEND = 0.5  # fraction of a bone, from each end, over which it blends with its neighbour joint
_TIP = 0.55  # radius at an End Site tip relative to the start of its capsule
_CAP_ANGLE = math.radians(55.0)  # the one intermediate ring of each hemispherical cap


class SkinningError(UnimateError, ValueError):
    """Bad skinning parameters (radius scale, segment count)."""


def _joint_radii(skel: Skeleton, ends: dict, size: float, radius_scale: float) -> np.ndarray:
    """(J,) body radius at every joint (see the module docstring).

    r_j ~ sqrt(load_j * longest adjacent bone_j): `load` (bone length carried by j, its own bone
    and whole subtree) makes a pelvis thicker than a toe, the adjacent bone keeps the radius
    proportional to the local bone length. Children keep at least 45% of their parent's radius
    (no wasp waists or pin necks), and everything is clamped by the rig size.
    """
    j = skel.num_joints
    length = skel.bone_lengths
    load = length.copy()
    longest = length.copy()
    for k, off in ends.items():
        load[k] += float(np.linalg.norm(off))
        longest[k] = max(longest[k], float(np.linalg.norm(off)))
    for k in range(j - 1, 0, -1):  # BFS: children after parents, so leaves first here
        p = skel.parents[k]
        load[p] += load[k]
        longest[p] = max(longest[p], length[k])
    r = 0.125 * np.sqrt(load * longest)
    for k in range(1, j):
        r[k] = max(r[k], 0.45 * r[skel.parents[k]])
    return radius_scale * np.clip(r, 0.01 * size, 0.1 * size)


def _lathe(origin, axis_u, xs, rhos, segments: int):
    """Surface of revolution: rings (x along `axis_u`, radius rho); rho == 0 ends are poles.

    Returns (vertices (N, 3), faces (F, 3), axial x of each vertex (N,)).
    """
    e1 = np.cross(axis_u, [1.0, 0.0, 0.0] if abs(axis_u[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis_u, e1)
    phi = 2 * np.pi * np.arange(segments) / segments
    circle = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2  # (S, 3)
    verts, xv, ring_ids = [], [], []
    pole = 1e-9 * max(rhos)  # sin(pi) is not 0: a vanishing ring is a pole
    for x, rho in zip(xs, rhos):
        if rho <= pole:
            ring_ids.append([len(verts)])
            verts.append(origin + x * axis_u)
            xv.append(x)
        else:
            ring_ids.append(list(range(len(verts), len(verts) + segments)))
            verts.extend(origin + x * axis_u + rho * circle)
            xv.extend([x] * segments)
    faces = []
    for a, b in zip(ring_ids[:-1], ring_ids[1:]):
        for i in range(segments):
            i1 = (i + 1) % segments
            if len(a) == 1:
                faces.append((a[0], b[i], b[i1]))
            elif len(b) == 1:
                faces.append((a[i], b[0], a[i1]))
            else:
                faces += [(a[i], b[i], b[i1]), (a[i], b[i1], a[i1])]
    return np.asarray(verts), np.asarray(faces, np.int64), np.asarray(xv)


def _orient_outward(verts, faces, start, end):
    """Flips faces whose normal points towards the segment start-end (the part's axis)."""
    tri = verts[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = tri.mean(1)
    seg = end - start
    den = float(seg @ seg)
    t = np.clip((centre - start) @ seg / den, 0.0, 1.0) if den > 0 else np.zeros(len(faces))
    out = centre - (start + t[:, None] * seg)
    flip = np.einsum("fa,fa->f", normal, out) < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def skin_rig(skeleton: Skeleton, radius_scale: float = 1.0, segments: int = 8) -> RiggedAsset:
    """A closed, outward-facing capsule mesh around `skeleton`'s rest pose, with LBS weights.

    Args:
      skeleton: BFS skeleton (identity rest rotations); End Sites get capsules too.
      radius_scale: multiplies every radius (1.0: the default build).
      segments: vertices around each capsule (>= 3).
    Returns:
      a `RiggedAsset` on `skeleton`: vertices (V, 3), faces (F, 3), joints / weights (V, 4)
      with rows summing to 1, no animations.
    """
    if int(segments) < 3:
        raise SkinningError(f"segments must be at least 3, got {segments}")
    if not (np.isfinite(radius_scale) and radius_scale > 0):
        raise SkinningError(f"radius_scale must be positive, got {radius_scale}")
    segments = int(segments)
    skel = skeleton
    rest = skel.rest_positions
    ends = {k: np.asarray(off, np.float64) for k, off in skel.end_sites}
    points = np.concatenate([rest] + [rest[k][None] + off for k, off in ends.items()])
    size = float(np.ptp(points, axis=0).max())
    if size <= 0:  # a single joint, or all joints at one point: a unit-ish ball
        size = 1.0
    radius = _joint_radii(skel, ends, size, radius_scale)
    parents = skel.parents

    # (owner, start, end, r0, r1, proximal joint or -1, distal joint or -1)
    bones = [(int(parents[k]), rest[parents[k]], rest[k], radius[parents[k]], radius[k],
              int(parents[parents[k]]) if parents[k] else -1, k) for k in range(1, skel.num_joints)]
    for k, off in ends.items():  # extremities (heads, snouts, toes): at least 30% as thick as long
        r0 = max(radius[k], 0.3 * float(np.linalg.norm(off)) * radius_scale)
        bones.append((k, rest[k], rest[k] + off, r0, _TIP * r0, int(parents[k]) if k else -1, -1))

    verts, faces, jts, wts = [], [], [], []
    n = 0

    def add(v, f, joint_rows, weight_rows):
        nonlocal n
        verts.append(v)
        faces.append(f + n)
        jts.append(joint_rows)
        wts.append(weight_rows)
        n += len(v)

    # The root: a sphere (the pelvis / body centre), moved by the root alone.
    r_root = 1.15 * radius[0]
    theta = np.linspace(0.0, np.pi, 6)
    up = np.array([0.0, 1.0, 0.0])
    v, f, _ = _lathe(rest[0], up, -r_root * np.cos(theta), r_root * np.sin(theta), segments)
    add(v, _orient_outward(v, f, rest[0], rest[0]), np.zeros((len(v), 4), np.int64),
        np.tile([1.0, 0.0, 0.0, 0.0], (len(v), 1)))

    ca, sa = math.cos(_CAP_ANGLE), math.sin(_CAP_ANGLE)
    for owner, a, b, r0, r1, prox, dist in bones:
        seg = b - a
        length = float(np.linalg.norm(seg))
        if length < 1e-6 * size:
            continue  # a zero-length bone has no direction; the joint's other parts cover it
        u = seg / length
        body = np.linspace(0.0, 1.0, 4)  # two inner rings so a bend spreads along the bone
        xs = np.concatenate([[-r0, -r0 * ca], body * length, [length + r1 * ca, length + r1]])
        rhos = np.concatenate([[0.0, r0 * sa], r0 + (r1 - r0) * body, [r1 * sa, 0.0]])
        v, f, x = _lathe(a, u, xs, rhos, segments)
        t = np.clip(x / length, 0.0, 1.0)
        w_prox = 0.5 * (1.0 - _smoothstep(t / _BLEND)) if prox >= 0 else np.zeros_like(t)
        w_dist = 0.5 * _smoothstep((t - 1.0 + _BLEND) / _BLEND) if dist >= 0 else np.zeros_like(t)
        weights = np.stack([1.0 - w_prox - w_dist, w_prox, w_dist, np.zeros_like(t)], 1)
        joints = np.tile([owner, prox if prox >= 0 else owner, dist if dist >= 0 else owner, owner],
                         (len(v), 1))
        add(v, _orient_outward(v, f, a, b), joints, weights)

    return RiggedAsset(skel, np.concatenate(verts), np.concatenate(faces), np.concatenate(jts),
                       np.concatenate(wts), name="skinned")


def make_demo_asset(out_path=None, seed: int = DEMO_SEED) -> RiggedAsset:
    """The bundled demo: a zoo quadruped (Mixamo-style names) skinned by `skin_rig`.

    Writes a GLB to `out_path` when given (atomic). Returns the asset.
    """
    rig = zoo.make_rig("quadruped", np.random.default_rng(seed), ["mixamo"])
    asset = dataclasses.replace(skin_rig(rig.skeleton), name="demo_quadruped")
    if out_path is not None:
        save_gltf(out_path, asset)
    return asset


def main(argv: list[str] | None = None) -> int:
    """`python -m unimate_jax.data.skinning --out unimate_jax/assets/demo_quadruped.glb`."""
    parser = argparse.ArgumentParser(prog="python -m unimate_jax.data.skinning",
                                     description="Writes the skinned demo quadruped as a GLB.")
    parser.add_argument("--out", required=True, help="output .glb path")
    parser.add_argument("--seed", type=int, default=DEMO_SEED, help="zoo rig seed")
    args = parser.parse_args(argv)
    asset = make_demo_asset(Path(args.out), seed=args.seed)
    print(f"wrote {args.out}: {asset.skeleton.num_joints} joints, {asset.num_vertices} vertices, "
          f"{len(asset.faces)} faces")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
