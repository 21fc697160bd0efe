"""The paper's held-out Truebones split (appendix, "Held-Out Evaluation Set").

Seven Truebones Zoo skeletons no training clip has, spanning six morphologies, 58 prompts in
all (Crab 10, Jaws 8, KingCobra 8, Parrot2 2, Leapord 12, Raindeer 8, Raptor 10), random seed 10.
Skeleton names keep the Truebones spelling (`Leapord`, `Raindeer`); prompts name the species.

The Truebones Zoo cannot be downloaded here: point the split at your copy, a folder holding
`<Character>/*.bvh` (or `<Character>_*.bvh` files) for the seven characters:

    unimate evaluate --config truebones --data-dir /data/Truebones_Zoo --checkpoint CKPT
    # or: --config truebones:data_dir=/data/Truebones_Zoo
    # or: UNIMATE_TRUEBONES_DIR=/data/Truebones_Zoo unimate evaluate --config truebones ...

The rig each character is animated on is its T-pose clip when it has one, else its first clip
in name order; FID compares against all of the character's clips (T-poses excluded).
"""
import os

import ml_collections

from unimate_jax.config_loading import apply_variants

SKELETONS = {
    "Crab": ("insectoid", (
        "A crab attacks forward.", "A crab lunges forward to attack.",
        "A crab strikes forward with its claws.", "A crab snaps its claws and attacks.",
        "A crab lowers its head and lies down.", "A crab collapses backward and lies down.",
        "A crab eats.", "A crab lies on its back.", "A crab strafes.",
        "A crab walks forward using its legs.")),
    "Parrot2": ("avian", (
        "A parrot preens its feathers.", "A parrot flaps its wings and glides forward.")),
    "Raindeer": ("quadrupedal", (
        "A reindeer attacks forward and strikes with its head.",
        "A reindeer charges forward with its antlers lowered.",
        "A reindeer thrusts its head forward to attack.",
        "A reindeer falls backward and lies on its side.", "A reindeer runs forward.",
        "A reindeer stands still.", "A reindeer walks forward.",
        "A reindeer lowers its head and snorts.")),
    "Jaws": ("marine", (
        "A shark bites to the left.", "A shark bites to the right.",
        "A shark thrashes in place with its jaws open.", "A shark swims forward with its jaws open.",
        "A shark swims forward and turns around.", "A shark swims forward.",
        "A shark swims to the left.", "A shark swims to the right.")),
    "Leapord": ("quadrupedal", (
        "A leopard attacks forward.", "A leopard crouches low and bites forward.",
        "A leopard collapses and lies on its side.", "A leopard falls backward and lies on its side.",
        "A leopard crouches low.", "A leopard growls with its head lowered.",
        "A leopard gets up from lying down.", "A leopard pounces forward.",
        "A leopard pounces forward and swipes with its front legs.", "A leopard runs forward.",
        "A leopard stands still.", "A leopard walks forward.")),
    "KingCobra": ("serpentine", (
        "A king cobra strikes forward with tail curled.", "A king cobra rears up and strikes forward.",
        "A king cobra strikes forward.", "A king cobra circles and bites its own tail.",
        "A king cobra raises its head.", "A king cobra stands still.",
        "A king cobra raises its head and holds a still pose.",
        "A king cobra throws its head back and falls forward.")),
    "Raptor": ("bipedal", (
        "A raptor attacks forward and strikes with its head.",
        "A raptor falls backward and lies on its side.", "A raptor walks forward at a brisk pace.",
        "A raptor lowers its head and lunges forward.", "A raptor stands still.",
        "A raptor holds a still standing pose.", "A raptor scratches with its right foreleg.",
        "A raptor roars while standing still.", "A raptor walks forward slowly.",
        "A raptor yawns with its head raised upward.")),
}


def get_config(arg: str = ""):
    c = ml_collections.ConfigDict()
    c.name = "truebones"
    c.kind = "truebones"
    c.seed = 10  # the paper's; generation noise of sample k uses seed + k
    c.data_dir = os.environ.get("UNIMATE_TRUEBONES_DIR", "")
    c.skeletons = ml_collections.ConfigDict(
        {name: {"morphology": m, "prompts": prompts} for name, (m, prompts) in SKELETONS.items()})
    c.frames = 0  # 0: the model's clip length
    c.samples = 5
    return apply_variants(c, arg, VARIANTS, what="truebones")


def _data_dir(config, value):
    config.data_dir = value or ""


VARIANTS = {"data_dir": _data_dir}  # data_dir=DIR: your Truebones folder
