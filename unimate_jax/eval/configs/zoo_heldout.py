"""The zoo held-out split: whole skeleton families and joint-naming styles no training clip had.

Rigs: every family that configs/default.py holds out (`data.zoo.held_out.HELD_OUT_FAMILIES`:
`spider`) and every seen family spelled in a held-out naming style (`HELD_OUT_STYLES`: Blender
`.L/.R`), drawn from the zoo with seed 5000. Training zoos draw their rigs from
`data.zoo_seed` (0) and the text-consistency judge from 7001/7002, so every skeleton here is
new to the model and to the judge. Prompts: for every rig and every scripted
motion of its family, one caption of a scripted clip of that motion (the zoo's paraphrases, with
the family's subject words). Reference clips for FID: `reference_clips` scripted clips per
(rig, motion), `clip_frames` long, cut to the generated length like the trainer's crops.

    unimate evaluate --config zoo_heldout --checkpoint default --steps 10

Variants (comma-separated): `tiny` (one held-out family rig and one held-out style rig, walk
and stand_still: the CPU smoke test), `rigs=N` (rigs per family and style), `refs=N`
(reference clips per motion), `motions=walk+jump` (only these motions), `families=spider`,
`styles=blender+unnamed`, `seen=biped+bird` (the held-out families, the naming styles and the
seen families drawn in them; an empty value: none).
"""
import ml_collections

from unimate_jax.config_loading import apply_variants, int_arg
from unimate_jax.data import zoo
from unimate_jax.data.zoo.held_out import HELD_OUT_FAMILIES, HELD_OUT_STYLES


def get_config(arg: str = ""):
    c = ml_collections.ConfigDict()
    c.name = "zoo_heldout"
    c.kind = "zoo"
    c.seed = 5000  # rigs, scripted references, prompt choice, generation noise (seed + sample)
    c.held_out_families = HELD_OUT_FAMILIES
    c.held_out_styles = HELD_OUT_STYLES
    c.seen_families = tuple(f for f in zoo.FAMILIES if f not in HELD_OUT_FAMILIES)
    c.rigs_per_family = 1
    c.motions = ()  # empty: every scripted motion of each family
    c.reference_clips = 8
    c.clip_frames = 90  # the training zoo's clip length (configs/default.py data.zoo_frames)
    c.frames = 0  # 0: the model's clip length
    c.samples = 5
    return apply_variants(c, arg, VARIANTS, what="zoo_heldout")


def _tiny(c, value):
    c.held_out_families = c.held_out_families[:1]
    c.seen_families = ("biped",)
    c.motions = ("walk", "stand_still")
    c.reference_clips = 3
    c.samples = 2


def _rigs(c, value):
    c.rigs_per_family = int_arg("rigs", value)


def _refs(c, value):
    c.reference_clips = int_arg("refs", value)


def _motions(c, value):
    c.motions = tuple((value or "").split("+"))


def _names(key):
    def handler(c, value):
        c[key] = tuple(v for v in (value or "").split("+") if v)
    return handler


VARIANTS = {"tiny": _tiny, "rigs": _rigs, "refs": _refs, "motions": _motions,
            "families": _names("held_out_families"), "styles": _names("held_out_styles"),
            "seen": _names("seen_families")}
