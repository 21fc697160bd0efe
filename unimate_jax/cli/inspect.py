"""`unimate inspect`: what the package reads from a rig file (no JAX: it stays fast)."""
from __future__ import annotations

import argparse
import json

from unimate_jax import io, names
from unimate_jax.cli import COMMANDS


def main(argv: list[str]) -> int:
    """`unimate inspect FILE [--json]`."""
    parser = argparse.ArgumentParser(prog="unimate inspect", description=COMMANDS["inspect"][1])
    parser.add_argument("file", help="one .bvh, .glb, .gltf or .fbx file")
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    args = parser.parse_args(argv)
    asset = io.load(args.file)
    skel = asset.skeleton
    std = names.standardize(skel.names)
    pair = names.facing_pair(std, skel.names)
    clips = [{"name": a.name, "frames": a.num_frames, "fps": a.fps,
              "seconds": round(a.num_frames / a.fps, 3)} for a in asset.animations]
    info = {
        "file": args.file,
        "joints": skel.num_joints,
        "diameter": round(skel.diameter(), 6),
        "vertices": int(len(asset.vertices)),
        "animations": clips,
        "facing_pair": {
            "right": None if pair.right is None else skel.names[pair.right],
            "left": None if pair.left is None else skel.names[pair.left],
            "source": pair.source, "body_axis": pair.body_axis},
        "skeleton": [{"index": j, "parent": int(skel.parents[j]) if j else None,
                      "name": skel.names[j], "standard_name": std[j]}
                     for j in range(skel.num_joints)],
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{args.file}: {skel.num_joints} joints, topology diameter {skel.diameter():.4g}, "
          f"{len(asset.vertices)} vertices")
    for c in clips:
        print(f"  animation {c['name']!r}: {c['frames']} frames at {c['fps']:g} fps ({c['seconds']:g} s)")
    fp = info["facing_pair"]
    print(f"  facing pair: {fp['source']}" + (f" (right/head {fp['right']!r}, left/tail {fp['left']!r})"
                                               if fp["right"] is not None else ""))
    print(f"  {'#':>3}  {'parent':>6}  {'raw name':<32} standard name")
    for row in info["skeleton"]:
        parent = "-" if row["parent"] is None else row["parent"]
        print(f"  {row['index']:>3}  {parent:>6}  {row['name']:<32} {row['standard_name']}")
    return 0
