"""The evaluation protocol behind `unimate evaluate`: a split, its clips, their metrics.

    unimate evaluate --config zoo_heldout --checkpoint CKPT [--out DIR] [--samples 5] ...

1. Split (`eval.splits`): a config names rigs and prompts (`load_split_config`, `build_split`).
2. Generation (`eval.generate`): every (rig, prompt) x `samples` into OUT/clips through the
   library side of `unimate sample`, resumable, with OUT/manifest.json guarding the folder.
3. Metrics (`eval.score`): FID, diversity, Skate / Slide, text consistency and the control
   figures per skeleton, per group and overall.
4. Tables (`eval.report`): the stdout table and the Markdown report.
"""
from __future__ import annotations

import re
import time
from pathlib import Path

from unimate_jax.eval.generate import checkpoint_identity, generate, sampling_cost
from unimate_jax.eval.report import finite_or_none, format_markdown, format_table
from unimate_jax.eval.score import score
from unimate_jax.eval.splits import ProtocolError, build_split, check_split, load_split_config, split_pairs
from unimate_jax.metrics.text_consistency import ActionClassifier

__all__ = ["evaluate", "default_out", "check_split", "format_table", "format_markdown", "ProtocolError"]


def evaluate(spec: str, *, checkpoint=None, out, samples: int | None = None, steps=None, cfg=None,
             batch_size: int = 16, data_dir=None, text_model=None, settings: dict | None = None,
             loader=None) -> dict:
    """Loads the split, generates its clips (resuming), scores them; returns the report.

    Args:
      spec: a packaged split's name (`eval.configs`) or a config file, with an optional ":variant".
      checkpoint: a model file or training workdir (None: the bundled default model).
      out: the evaluation folder (rigs/, pairs.jsonl, clips/, manifest.json).
      samples: clips per prompt (default: the split's, 5).
      steps, cfg: sampler steps and CFG scale (None: the model's).
      data_dir: the Truebones folder (truebones split).
      text_model: the judge's .npz (None: the bundled one).
      settings, loader: a converted released model's settings (normalization, solver, text
        encoder, face; in the manifest and the report) and loader(split) -> its animator
        (`eval.generate.generate`).
    """
    t0 = time.perf_counter()
    config = load_split_config(spec, data_dir)
    classifier = ActionClassifier.load(text_model)
    samples = int(samples or config.get("samples", 5))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    split = build_split(config, out)
    pairs = split_pairs(split, samples, int(config.get("frames", 0)) or None)
    t1 = time.perf_counter()
    paths = generate(split, pairs, out, checkpoint=checkpoint, steps=steps, cfg=cfg, batch_size=batch_size,
                     settings=settings, loader=loader)
    t2 = time.perf_counter()
    report = score(split, pairs, paths, classifier)
    t3 = time.perf_counter()
    meta = classifier.meta.get("report", {})
    header = {"split": split.name, "spec": str(spec), "kind": split.kind, "seed": split.seed,
              "checkpoint": checkpoint_identity(checkpoint)["path"], "samples": samples,
              "steps": steps, "cfg": cfg, "prompts": split.num_prompts, "clips": len(pairs),
              "out": str(out),
              "text_model": {"path": str(text_model or "bundled"), "zoo_test_top1": meta.get("top1"),
                             "zoo_shuffled_top1": meta.get("shuffled_top1"),
                             "held_out_family_top1": meta.get("held_out_family_top1")},
              **({"converted": dict(settings)} if settings is not None else {}),
              "seconds": {"split": t1 - t0, "generate": t2 - t1, "metrics": t3 - t2, "total": t3 - t0}}
    cost = sampling_cost(out)  # per clip over every run (this one may have resumed them all)
    header["seconds"]["sample_per_clip"] = cost["seconds"] / cost["clips"] if cost else None
    return finite_or_none({**header, **report})


def default_out(spec: str) -> Path:
    """evaluation/<split>[_<variant>] for a spec."""
    path, _, variant = str(spec).partition(":")
    name = Path(path).stem
    return Path("evaluation") / (name + (f"_{re.sub(r'[^A-Za-z0-9]+', '-', variant).strip('-')}" if variant else ""))
