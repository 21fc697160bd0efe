"""The held-out check of a model's text control: rigs it never saw, prompts users write.

Rigs: the zoo families a config holds out (configs/default.py: `spider`), and seen families
spelled in held-out naming styles (`blender`), all drawn with a seed the training zoo never
uses, so every skeleton is new. Prompts: the bare verb phrases users type.
"""
from __future__ import annotations

import dataclasses

import numpy as np

PROMPTS = {"walk": "walks forward", "stand": "stands still", "jump": "jumps"}
EVAL_SEED = 1000  # the training zoo draws rigs from seed 0


@dataclasses.dataclass(frozen=True)
class HeldOutRig:
    family: str
    style: str
    skeleton: object


def held_out_rigs(families=("spider",), styles=("blender",), seen_families=("biped", "quadruped", "bird"),
                  per_family: int = 1) -> list[HeldOutRig]:
    """Held-out families (in every held-out style) + seen families in the held-out styles."""
    from unimate_jax.data import zoo

    out = []
    for family in tuple(families) + tuple(f for f in seen_families if f not in families):
        for style in styles:
            for k in range(per_family):
                rng = np.random.default_rng([EVAL_SEED, zoo.FAMILIES.index(family), k])
                out.append(HeldOutRig(family, style, zoo.make_rig(family, rng, [style]).skeleton))
    return out


def control_table(animator, rigs, *, samples: int = 2, steps=None, cfg=None, seed: int = 0) -> list[dict]:
    """One row per (rig, prompt kind) with the mean `eval.control_figures` over `samples` clips.

    Every rig, prompt and sample goes through one `Animator.generate` call (grouped by joint
    bucket into batched sampler calls).
    """
    from unimate_jax.inference.request import Request
    from unimate_jax.eval.control import control_figures

    prepared = [animator.prepare(r.skeleton) for r in rigs]
    reqs, keys = [], []
    for r, rig in zip(rigs, prepared):
        for kind, prompt in PROMPTS.items():
            for s in range(samples):
                reqs.append(Request(rig, prompt, seed, s, int(animator.config.model.num_frames)))
                keys.append((r.family, r.style, kind))
    clips = animator.generate(reqs, steps=steps, cfg=cfg, batch_size=16)
    rows: dict = {}
    for key, clip in zip(keys, clips):
        rows.setdefault(key, []).append(control_figures(clip).as_dict())
    out = []
    for (family, style, kind), figs in rows.items():
        mean = {k: float(np.mean([f[k] for f in figs])) for k in figs[0] if k != "finite"}
        out.append(dict(family=family, style=style, prompt=PROMPTS[kind], kind=kind,
                        finite=all(f["finite"] for f in figs),
                        worst_penetration=float(max(f["penetration"] for f in figs)), **mean))
    return out


def summarize(rows: list[dict]) -> list[dict]:
    """Per (family, style): walk vs stand travel, jump lift, articulation, worst penetration."""
    by = {}
    for r in rows:
        by.setdefault((r["family"], r["style"]), {})[r["kind"]] = r
    out = []
    for (family, style), k in by.items():
        out.append(dict(family=family, style=style,
                        walk_travel=k["walk"]["travel"], stand_travel=k["stand"]["travel"],
                        jump_lift=k["jump"]["lift"], stand_lift=k["stand"]["lift"],
                        articulation=min(r["articulation"] for r in k.values()),
                        penetration=max(r["worst_penetration"] for r in k.values()),
                        bone_error=max(r["bone_error"] for r in k.values()),
                        finite=all(r["finite"] for r in k.values())))
    return out
