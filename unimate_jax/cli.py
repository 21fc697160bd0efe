"""The `unimate` command line.

Each subcommand lives in the module that owns the concept and exposes `main(argv)`; this file
only dispatches, so `unimate --help` and `unimate inspect` never import JAX. Errors caused by
bad input (`UnimateError`, missing files) are printed as one line with exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys

from unimate_jax.errors import UnimateError

# name -> (module with main(argv), one-line description)
COMMANDS = {
    "animate": ("unimate_jax.animate_cli:animate_main", "animate a rigged asset (.glb/.gltf/.bvh/.fbx) from a text prompt"),
    "sample": ("unimate_jax.animate_cli:sample_main", "batch sampling for evaluation from a JSONL of (asset, prompt, seed, frames)"),
    "inbetween": ("unimate_jax.applications_cli:inbetween_main", "in-betweening: a clip from one pose of a motion to another, under a prompt"),
    "edit": ("unimate_jax.applications_cli:edit_main", "motion editing: resample chosen joints (upper_body, left_arm, names) under a new prompt"),
    "transfer": ("unimate_jax.applications_cli:transfer_main", "text-mediated transfer: one prompt (or a motion's caption) animates several rigs"),
    "evaluate": ("unimate_jax.eval_cli:main", "evaluate a checkpoint on a held-out split (FID, diversity, foot sliding, text consistency)"),
    "export": ("unimate_jax.model_file", "write a training workdir's EMA params + stats + config as one model file"),
    "inspect": ("unimate_jax.cli", "print joints, frames, fps, standardised names and the facing pair of a BVH/GLB file"),
    "model-info": ("unimate_jax.model.info", "print the parameter count and forward FLOPs of a model config"),
    "zoo": ("unimate_jax.data.zoo.writer", "generate the procedural skeleton zoo (BVH + captions)"),
    "preprocess": ("unimate_jax.data.curation", "curate BVH/glTF sources into training shards (Alg. 1)"),
    "train": ("unimate_jax.train.loop", "train TADiT from a config (resumes automatically)"),
}


def _top_level_help() -> str:
    lines = ["usage: unimate COMMAND [ARGS...]", "", "UniMate in JAX: animate skeletons of any topology from text.", "", "commands:"]
    lines += [f"  {name:<12} {desc}" for name, (_, desc) in COMMANDS.items()]
    lines += ["", "Run `unimate COMMAND --help` for the options of a command."]
    return "\n".join(lines)


def inspect_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="unimate inspect", description=COMMANDS["inspect"][1])
    parser.add_argument("file", help="a .bvh, .glb or .gltf file")
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    args = parser.parse_args(argv)

    from unimate_jax import io, names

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


class UsageError(UnimateError):
    """Bad command-line arguments (argparse's complaint, as one line)."""


def _raise_usage_error(parser: argparse.ArgumentParser, message: str):
    raise UsageError(f"{parser.prog}: {message} (see {parser.prog} --help)")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_top_level_help())
        return 0
    if argv[0] in ("-V", "--version"):
        from unimate_jax import __version__
        print(f"unimate-jax {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"error: unknown command {name!r}; choose from {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    # argparse prints two lines (usage + error) and exits; every subcommand's parser reports a
    # bad argument as one `error:` line with exit code 2 instead.
    default_error = argparse.ArgumentParser.error
    argparse.ArgumentParser.error = _raise_usage_error
    try:
        if name == "inspect":
            return inspect_main(rest) or 0
        module_name, _, func = COMMANDS[name][0].partition(":")
        module = importlib.import_module(module_name)
        return getattr(module, func or "main")(rest) or 0
    except UnimateError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `unimate inspect X | head`: the reader left, which is fine
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # missing files, unwritable outputs, full disks: one line, exit 2
        where = f": {e.filename}" if getattr(e, "filename", None) else ""
        print(f"error: {e.strerror or e}{where}", file=sys.stderr)
        return 2
    finally:
        argparse.ArgumentParser.error = default_error

if __name__ == "__main__":
    sys.exit(main())
