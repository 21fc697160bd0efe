"""The zoo held-out split: whole skeleton families and joint-naming styles no training clip had.

Rigs: every family that configs/default.py holds out (`HELD_OUT_FAMILIES`: `spider`) and every
seen family spelled in a held-out naming style (`HELD_OUT_STYLES`: Blender `.L/.R`), drawn from
the zoo with seed 5000. Training zoos draw their rigs from `data.zoo_seed` (0), the control
check of `eval.held_out` from 1000 and the text-consistency judge from 7001/7002, so every
skeleton here is new to the model and to the judge. Prompts: for every rig and every scripted
motion of its family, one caption of a scripted clip of that motion (the zoo's paraphrases, with
the family's subject words). Reference clips for FID: `reference_clips` scripted clips per
(rig, motion), `clip_frames` long, cut to the generated length like the trainer's crops.

    unimate evaluate --config zoo_heldout --checkpoint default --steps 10

Variants (comma-separated): `tiny` (one held-out family rig and one held-out style rig, walk
and stand_still: the CPU smoke test), `rigs=N` (rigs per family and style), `refs=N`
(reference clips per motion), `motions=walk+jump` (only these motions).
"""
import importlib.util
import pathlib

import ml_collections

_TRAIN_CONFIG = pathlib.Path(__file__).resolve().parents[1] / "default.py"


def _training_held_out():
    spec = importlib.util.spec_from_file_location("_unimate_default_config", _TRAIN_CONFIG)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return tuple(module.HELD_OUT_FAMILIES), tuple(module.HELD_OUT_STYLES)


def get_config(arg: str = ""):
    from unimate_jax.data import zoo

    families, styles = _training_held_out()
    c = ml_collections.ConfigDict()
    c.name = "zoo_heldout"
    c.kind = "zoo"
    c.train_config = str(_TRAIN_CONFIG)
    c.seed = 5000  # rigs, scripted references, prompt choice, generation noise (seed + sample)
    c.held_out_families = families
    c.held_out_styles = styles
    c.seen_families = tuple(f for f in zoo.FAMILIES if f not in families)
    c.rigs_per_family = 1
    c.motions = ()  # empty: every scripted motion of each family
    c.reference_clips = 8
    c.clip_frames = 90  # the training zoo's clip length (configs/default.py data.zoo_frames)
    c.frames = 0  # 0: the model's clip length
    c.samples = 5
    for token in filter(None, (t.strip() for t in arg.split(","))):
        key, _, value = token.partition("=")
        if key == "tiny":
            c.held_out_families = families[:1]
            c.seen_families = ("biped",)
            c.motions = ("walk", "stand_still")
            c.reference_clips = 3
            c.samples = 2
        elif key == "rigs":
            c.rigs_per_family = int(value)
        elif key == "refs":
            c.reference_clips = int(value)
        elif key == "motions":
            c.motions = tuple(value.split("+"))
        else:
            raise ValueError(f"unknown zoo_heldout variant {token!r} (tiny, rigs=N, refs=N, motions=a+b)")
    return c
