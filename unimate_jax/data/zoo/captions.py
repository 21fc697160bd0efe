"""Captions of the zoo's clips: paraphrase templates per motion and the subject words per family.

A template has `{s}` for the subject ("A dog walks forward."); a motion's templates may depend on
what its script generated (`info`: jump up vs forward, the waving side, flap in place vs rising).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

# Motion name -> info -> caption templates.
TEMPLATES: dict[str, Callable[[dict], tuple[str, ...]]] = {
    "walk": lambda i: ("{s} walks forward.", "{s} walks straight ahead.",
                       "{s} moves forward at a steady walking pace.",
                       "{s} is walking forward.", "{s} takes a few steps forward."),
    "run": lambda i: ("{s} runs forward.", "{s} runs straight ahead quickly.",
                      "{s} moves forward at a running pace.",
                      "{s} is running forward fast.", "{s} sprints ahead."),
    "turn_left": lambda i: ("{s} turns to the left.", "{s} turns toward its left.",
                            "{s} rotates its body to face left."),
    "turn_right": lambda i: ("{s} turns to the right.", "{s} turns toward its right.",
                             "{s} rotates its body to face right."),
    "jump": lambda i: (
        ("{s} jumps forward.", "{s} crouches and leaps forward.", "{s} springs forward and lands.",
         "{s} jumps.", "{s} leaps into the air.")
        if i.get("forward") else
        ("{s} jumps up in place.", "{s} crouches down and springs upward.", "{s} hops straight up and lands.",
         "{s} jumps.", "{s} leaps into the air.")),
    "stand_still": lambda i: ("{s} stands still.", "{s} stays idle in place.",
                              "{s} rests in place, breathing slowly.",
                              "{s} stands in place without moving.",
                              "{s} is standing idle."),
    "lie_down": lambda i: ("{s} lies down.", "{s} lowers itself to the ground and lies down.",
                           "{s} gets down and rests on the ground."),
    "wave": lambda i: (f"{{s}} waves with its {i['side']} hand.",
                       f"{{s}} raises its {i['side']} arm and waves.",
                       "{s} waves hello in place."),
    "wag_tail": lambda i: ("{s} wags its tail.", "{s} swings its tail from side to side.",
                           "{s} stands in place and wags its tail."),
    "flap_wings": lambda i: (
        ("{s} flaps its wings and rises.", "{s} beats its wings and lifts off.", "{s} takes off flapping its wings.")
        if i.get("rise") else
        ("{s} flaps its wings in place.", "{s} beats its wings without moving.", "{s} stands and flaps its wings.")),
    "slither": lambda i: ("{s} slithers forward.", "{s} glides forward with its body waving.",
                          "{s} crawls forward in a wavy line."),
    "swim": lambda i: ("{s} swims forward.", "{s} swims ahead beating its tail.",
                       "{s} moves forward through the water."),
    "strike_forward": lambda i: ("{s} strikes forward.", "{s} lunges forward to attack.",
                                 "{s} pulls back and snaps forward."),
    "rotate_base": lambda i: (
        ("{s} rotates its base to the left.", "{s} turns its base counterclockwise.", "{s} swivels to the left.")
        if i["angle"] > 0 else
        ("{s} rotates its base to the right.", "{s} turns its base clockwise.", "{s} swivels to the right.")),
    "pick_and_place": lambda i: (
        "{s} picks up an object and places it to the side.", "{s} reaches down, grabs something and moves it.",
        "{s} lifts an object, rotates and sets it down."),
}

# The subject words users write for each family.
SUBJECTS: dict[str, tuple[str, ...]] = {
    "biped": ("A person", "A humanoid character", "A biped", "A man", "A woman", "A character"),
    "quadruped": ("A four-legged animal", "A quadruped", "A dog-like animal", "A dog", "A horse", "A cat",
                  "A wolf"),
    "hexapod": ("An insect", "A six-legged insect", "A beetle-like bug", "A beetle", "An ant"),
    "spider": ("A spider", "An eight-legged spider", "A spider-like creature", "A tarantula"),
    "crab": ("A crab", "A crustacean", "A crab-like creature", "A lobster"),
    "snake": ("A snake", "A serpent", "A legless reptile", "A cobra"),
    "fish": ("A fish", "A swimming fish", "A fish-like creature", "A shark", "A goldfish"),
    "bird": ("A bird", "A two-legged bird", "A feathered bird", "A chicken", "A crow"),
    "robot_arm": ("A robot arm", "A robotic arm", "An industrial arm", "A manipulator"),
    "desk_lamp": ("A desk lamp", "A lamp", "An articulated lamp"),
}


def paraphrases(family: str, templates: tuple[str, ...], rng: np.random.Generator) -> tuple[str, ...]:
    """The captions of one clip: the family's subjects rotate over the templates (from a start
    drawn from `rng`), plus the bare verb phrase of the first one ("walks forward."), the way
    users often write a prompt."""
    subjects = SUBJECTS[family]
    start = int(rng.integers(len(subjects)))
    captions = tuple(t.format(s=subjects[(start + k) % len(subjects)]) for k, t in enumerate(templates))
    return captions + (templates[0].replace("{s} ", ""),)
