"""`unimate preview`: renders an existing clip the way `--preview` does (no JAX: it only draws).

Every input and output is checked before anything is loaded; the movie is written atomically
(`preview.render_preview`), so a failed run leaves no file and keeps an older one.
"""
from __future__ import annotations

import argparse
import pathlib
import time

from unimate_jax import io
from unimate_jax.applications.frames import ApplicationError, load_motion, match_rig
from unimate_jax.cli import common
from unimate_jax.preview import render_preview


def _check_file(path: str, flag: str) -> pathlib.Path:
    """An existing file of a type `io.load` reads."""
    p = pathlib.Path(path)
    if p.is_dir():
        raise common.CommandError(f"{flag} {path} is a folder; give a file "
                                  f"({', '.join(io.SUFFIXES)})")
    if p.suffix.lower() not in io.SUFFIXES:
        raise common.CommandError(f"{flag} {path}: unsupported file type {p.suffix or '(none)'!r}; "
                                  f"expected one of {', '.join(io.SUFFIXES)}")
    if not p.is_file():
        raise common.CommandError(f"{flag} {path}: no such file")
    return p


def main(argv=None) -> int:
    """`unimate preview CLIP --out FILE.gif|.mp4 [--asset RIG] [--clip NAME|INDEX] [--title T]`."""
    p = argparse.ArgumentParser(prog="unimate preview", description=(
        "Render an existing clip (.bvh, .glb, .gltf, .fbx) as a .gif (or .mp4 with ffmpeg) the "
        "way --preview does: the skinned mesh and the skeleton from a 3/4 camera that follows "
        "the root, over a ground grid. A GLB/glTF clip is drawn on its own mesh; a BVH has "
        "none, so it is drawn as a skeleton unless --asset gives the rig's mesh."))
    p.add_argument("clip", metavar="CLIP", help="the clip: a .bvh, or a .glb/.gltf/.fbx with animations")
    p.add_argument("--out", required=True, help="output .gif (or .mp4, needs ffmpeg on PATH)")
    p.add_argument("--asset", help="draw the clip on this rig's mesh (.glb/.gltf/.fbx; same joint "
                                   "names and parents as the clip, e.g. the GLB a BVH was "
                                   "animated from); the clip's rotations and root path on the "
                                   "rig's own bone lengths, at 30 fps")
    p.add_argument("--clip", dest="which", metavar="NAME|INDEX",
                   help="which animation of a multi-animation file (default the first: the one "
                        "`unimate animate` writes, which Blender activates and viewers play)")
    p.add_argument("--title", help="the line above the picture (default the animation's name)")
    args = p.parse_args(argv)

    src = _check_file(args.clip, "CLIP")
    rig_path = _check_file(args.asset, "--asset") if args.asset else None
    out = common.check_preview(args.out, flag="--out")[0]

    t0 = time.perf_counter()
    loaded = io.load(src)
    clip = load_motion(loaded, args.which, "clip")
    label = f"{src.name} animation {clip.name!r}" if clip.name else src.name
    mesh, mesh_from = (loaded, src) if loaded.num_vertices else (None, None)
    if rig_path is not None:
        rig = io.load(rig_path)
        try:
            clip = match_rig(rig, clip, f"clip {label}")
        except ApplicationError as e:
            raise common.CommandError(f"--asset {rig_path}: {e}") from None
        mesh, mesh_from = (rig, rig_path) if rig.num_vertices else (None, None)
    t1 = time.perf_counter()
    render_preview(out, clip, mesh, title=args.title)
    t2 = time.perf_counter()
    drawn = (f"on the mesh of {mesh_from.name} ({mesh.num_vertices} vertices)" if mesh is not None
             else "as a skeleton (no mesh; --asset RIG.glb draws one)")
    print(f"clip: {label}: {clip.num_frames} frames at {clip.fps:g} fps "
          f"({clip.num_frames / clip.fps:.2f} s), {clip.num_joints} joints, drawn {drawn}")
    print(f"time: load {t1 - t0:.2f} s, render {t2 - t1:.2f} s; total {t2 - t0:.2f} s")
    print(f"wrote {out}")
    return 0
