"""The control check: on held-out zoo rigs, do a model's clips do what bare verb prompts ask?

Rigs: those of a zoo split config (`eval.splits.zoo_split_rigs`; `zoo_heldout` holds out the
`spider` family and the Blender `.L/.R` naming style, drawn with the split's seed 5000, so every
skeleton is new to the model). Prompts: the bare verb phrases users type (`PROMPTS`). Figures:
`metrics.control` (travel, lift, articulation, penetration, bone error), meaned over samples.

    config = load_split_config("zoo_heldout:styles=blender+unnamed")
    rows = control_table(Animator.load(), config, samples=2)
"""
from __future__ import annotations

import numpy as np

from unimate_jax.eval.splits import zoo_split_rigs
from unimate_jax.family.request import Request
from unimate_jax.metrics.control import control_figures

PROMPTS = {"walk": "walks forward", "stand": "stands still", "jump": "jumps"}


def control_table(animator, config, *, samples: int = 2, steps=None, cfg=None, seed: int = 0) -> list[dict]:
    """One row per (rig, prompt kind) with the mean `metrics.control_figures` over `samples` clips.

    Every rig of the zoo split `config`, prompt and sample goes through one `Animator.generate`
    call (grouped by joint bucket into batched sampler calls); sample s uses seed `seed`, sample s.
    """
    rigs = zoo_split_rigs(config)
    prepared = [animator.prepare(r.rig.skeleton) for r in rigs]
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
