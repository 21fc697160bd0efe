"""Rig + prompt -> animation: the one inference path that every generating command uses, over
any model family (`unimate_jax.family`: the paper family and the released one).

    Animator.load(checkpoint)            the family named by the model file's own metadata
    -> family.prepare(asset)             names, facing, canonical rig, descriptors, embeddings
    -> generate(requests)                grouped by (joint bucket, frames); ONE sampler call per
                                         chunk (prompts x samples x rigs batched, CFG halves in
                                         the same forward: `family.sample` on `solver`)
    -> family.decode                     back to the asset's own frame, units and joint order

Foot locking (`Animator(foot_lock=True)`, `--foot-lock`): each decoded clip goes through
`post.lock_and_measure` (the family's decoder says in which frame); held entries are skipped,
so held values stay exact. `Animator.last_foot_lock` keeps one `post.FootLockReport` per clip
of the last call (contact joints, segments, Skate / Slide before and after, time).

    from unimate_jax.inference import Animator
    animator = Animator.load()                                # the bundled default model
    clips = animator.animate("rig.glb", ["a dog walks forward"], samples=2)
"""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from unimate_jax import official
from unimate_jax.family.paper import PaperFamily
from unimate_jax.family.request import AnimateError, Request
from unimate_jax.inference import model_file
from unimate_jax.inference.bundled import model_family
from unimate_jax.official.condition import model_limits
from unimate_jax.official.released import ReleasedFamily
from unimate_jax.official.text import FlanT5


class Animator:
    """A model family + the generic sampling loop; `animate` turns rigs and prompts into clips.

    Attributes:
      family: the model family (`family.paper.PaperFamily`, `official.released.ReleasedFamily`).
      foot_lock: lock planted feet of every decoded clip (`post.foot_lock`; off by default).
      last_foot_lock: one `post.FootLockReport` per clip of the last `generate` (request
        order; a chain's report per sample pools its segments); empty with foot_lock off.
      timings: seconds per stage of the last call (rig, text, compile, sample, decode, and
        foot_lock when on; decode excludes it).
      last_evaluations: velocity evaluations per sampler call of the last `generate`.
      progress: None, or a function of one string called after every sampler call of
        `generate` (and every window of a windowed application) with a line such as "sampled 3
        clips of 60 frames in 8.1 s" (the commands print it to stderr with the elapsed time).
    """

    def __init__(self, family, *, foot_lock: bool = False, **paper_options):
        if isinstance(family, model_file.ModelFile):  # a paper-family model file, as it always was
            family = PaperFamily(family, **paper_options)
        elif paper_options:
            raise AnimateError(f"options {sorted(paper_options)} belong to the family, not the Animator")
        self.family = family
        self.foot_lock = bool(foot_lock)
        self.progress = None
        self.reset()

    @classmethod
    def load(cls, checkpoint=None, *, foot_lock: bool = False, text_encoder=None,
             **options) -> "Animator":
        """The Animator of a model, over the family its own metadata names (`bundled.model_family`).

        None: the bundled default model; a path: a model file written by `unimate export`, or a
        converted released model (`unimate convert`: the released family, its FLAN-T5 from
        `text_encoder` or `$UNIMATE_TEXT_ENCODER`); a `ModelFile` (a training workdir:
        `Animator(train.export.from_workdir(workdir))`). `options` go to the family
        (`PaperFamily`: root_trajectory, ground_clamp, precision; `ReleasedFamily`:
        normalization, solver, face, precision)."""
        if model_family(checkpoint) == "released":
            model = official.load(checkpoint)
            text = FlanT5.load(text_encoder, width=model_limits(model)[2])
            return cls(ReleasedFamily(model, text, source=str(checkpoint), **options),
                       foot_lock=foot_lock)
        if text_encoder is not None:
            raise AnimateError("text_encoder= is a converted model's FLAN-T5 folder; this model's "
                               "text encoder is named by its own config")
        return cls(PaperFamily(model_file.resolve(checkpoint), **options), foot_lock=foot_lock)

    # ------------------------------------------------------------------ what the family says
    @property
    def window(self) -> int:
        """Frames of one sampler window (longer clips chain windows)."""
        return self.family.window

    @property
    def max_joints(self) -> int:
        return self.family.max_joints

    def __getattr__(self, name):
        # The family's own attributes (config, model_file, stats, text, root_trajectory, ...)
        # read through the Animator, so code written against one family keeps working.
        if name == "family":
            raise AttributeError(name)
        return getattr(self.family, name)

    def reset(self) -> None:
        """Starts a call (one `generate`, or the windows of an application): its `timings`,
        `last_foot_lock` and `last_evaluations` empty."""
        self.timings = {"text": 0.0, "compile": 0.0, "sample": 0.0, "decode": 0.0}
        self.last_foot_lock = []
        self.last_evaluations = []

    def report(self, line: str) -> None:
        """Hands one progress line to `progress` (nothing when it is None)."""
        if self.progress is not None:
            self.progress(line)

    def prepare(self, asset, **options):
        """The family's prepared rig of `asset` (a path, `io.RiggedAsset`, `Animation`, ...)."""
        return self.family.prepare(asset, **options)

    def check_frames(self, frames) -> int:
        return self.family.check_frames(frames)

    # ------------------------------------------------------------------ sampling
    def generate(self, requests: Sequence[Request], *, steps: int | None = None,
                 cfg: float | None = None, batch_size: int | None = None,
                 label: str | None = None) -> list:
        """Clips (source-frame `Animation`s, in request order) for `requests`.

        Requests are grouped by (joint bucket, frames); each group runs as ONE sampler call of
        batch `len(group)`, or in chunks of `batch_size`. A shorter last chunk is padded by
        repetition to the next power of two (at most `batch_size`): a group of 3 runs at batch 4,
        not 16, and a bucket compiles at most log2(batch_size) + 1 batch shapes. After each
        sampler call one line goes to `progress` (prefixed by `label`, e.g. "window 2/4").
        """
        self.reset()
        if self.foot_lock:
            self.timings["foot_lock"] = 0.0
        feats = self.features(requests, steps=steps, cfg=cfg, batch_size=batch_size, label=label)
        t1 = time.perf_counter()
        out, locks = [], []
        for x, r in zip(feats, requests):
            clip, lock = self.family.decode(x, r, self.foot_lock)
            out.append(clip)
            locks.append(lock)
            if lock is not None:
                self.timings["foot_lock"] += lock.seconds
                self.timings["decode"] -= lock.seconds
        self.timings["decode"] += time.perf_counter() - t1
        self.last_foot_lock = locks if self.foot_lock else []
        return out

    def features(self, requests: Sequence[Request], *, steps: int | None = None,
                 cfg: float | None = None, batch_size: int | None = None,
                 label: str | None = None) -> list:
        """Per request (in order), its sampler output in the family's feature layout, not
        decoded (batched as `generate` says); the stage seconds add to `timings`."""
        family = self.family
        steps = int(steps or family.default_steps)
        if steps < 1:
            raise AnimateError(f"steps must be >= 1, got {steps}")
        cfg = float(family.default_cfg if cfg is None else cfg)
        if not np.isfinite(cfg):
            raise AnimateError(f"cfg must be a finite number, got {cfg}")
        timings = self.timings
        for key in ("text", "compile", "sample", "decode"):
            timings.setdefault(key, 0.0)
        t0 = time.perf_counter()
        text = family.encode_prompts({r.prompt: family.check_prompt(r.prompt) for r in requests})
        timings["text"] += time.perf_counter() - t0

        groups: dict[tuple, list[int]] = {}
        for i, r in enumerate(requests):
            t = family.check_frames(r.frames)
            try:
                family.check_request(r, t)
            except AnimateError as e:
                raise AnimateError(f"request {i}: {e}") from None
            groups.setdefault((r.rig.bucket, t), []).append(i)
        out: list = [None] * len(requests)
        calls = sum(-(-len(m) // (batch_size or len(m))) for m in groups.values())
        call = 0
        for (_, t), members in groups.items():
            size = batch_size or len(members)
            for start in range(0, len(members), size):
                call += 1
                t_call = time.perf_counter()
                chunk = members[start:start + size]
                padded = min(size, 1 << (len(chunk) - 1).bit_length())  # no-op for a full chunk
                rows = chunk + [chunk[-1]] * (padded - len(chunk))
                x, info = family.sample([requests[i] for i in rows], text, t, steps, cfg)
                timings["compile"] += info.get("compile", 0.0)
                timings["sample"] += info.get("sample", 0.0)
                self.last_evaluations.append(info.get("nfe"))
                for n, i in enumerate(chunk):
                    out[i] = x[n]
                if self.progress is not None:
                    self.report((f"{label}: " if label else "") + f"sampled {len(chunk)} clip"
                                + ("s" if len(chunk) > 1 else "") + f" of {t} frames"
                                + (f" (call {call}/{calls})" if calls > 1 else "")
                                + f" in {time.perf_counter() - t_call:.1f} s")
        return out

    def animate(self, asset, prompts, *, frames=None, seed: int = 0, steps=None, cfg=None,
                samples: int = 1) -> list:
        """`samples` clips per prompt on one rig, prompt-major: [p0 s0, p0 s1, ..., p1 s0, ...].

        Args:
          asset: a path, `io.RiggedAsset`, `Animation` or `Skeleton` (or a prepared rig).
          prompts: a string or a list of strings.
          frames: clip length (default: the model's, 60 at 30 fps).
          seed: base seed; sample k of every prompt uses noise drawn from (seed, k).
          steps, cfg: solver steps and CFG scale (default: the family's).
        Returns:
          `Animation`s in the asset's own frame: its axes, units, rest pose, joint order and
          raw names.
        """
        if samples < 1:
            raise AnimateError(f"samples must be >= 1, got {samples}")
        t0 = time.perf_counter()
        rig = asset if hasattr(asset, "bucket") else self.prepare(asset)
        rig_time = time.perf_counter() - t0
        prompts = [prompts] if isinstance(prompts, str) else list(prompts)
        if not prompts:
            raise AnimateError("no prompt given")
        reqs = [Request(rig, p, seed, k, self.check_frames(frames)) for p in prompts for k in range(samples)]
        clips = self.generate(reqs, steps=steps, cfg=cfg)
        self.timings = {"rig": rig_time, **self.timings}
        return clips

