"""A converted released model wherever our `Animator` is used (animate, sample, transfer).

    animator = OfficialAnimator(official.load(path), FlanT5.load(dir, width=768),
                                normalization="objaverse", solver="euler")
    rig = animator.prepare(asset)                  # canonical rig + joint-axis conditioning
    clips = animator.animate(rig, prompts, seed=0, samples=1)   # -> [Animation] on the asset

Path: rig -> `official.condition`'s entries (joint names embedded once per rig, padded to the
model's slots) -> one batched `official.sample` per chunk (the Euler samplers integrate the
slots up to the chunk's largest rig, exactly on CPU and rounded up to 8 on accelerators,
`solver.default_slot_multiple`: the rig's `bucket`; rigs of one bucket share a
compiled sampler) -> `official.to_animation` in the asset's frame, units and joint order ->
with `foot_lock`, `post.lock_and_measure` (the asset's frame is y up, as the official pipeline
takes every asset). `precision="bfloat16"` runs the denoiser's compute in bfloat16
(the model config's `dtype`; params stay float32). The released models generate 60 feature
frames at the rig's model rate (30 fps for 30/60/120 fps sources); the flow starts from seeded
Gaussian noise in (slots, 12, 60).

The duck-typed part of `inference.Animator` that `inference.batch.sample_pairs` uses is kept:
`check_frames`, `prepare` (a rig with `.bucket`), `generate(requests, ...)`, `last_foot_lock`.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Sequence

import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.official.condition import caption, load_asset, model_limits, rig_conditioning
from unimate_jax.official.representation import WINDOW, to_animation
from unimate_jax.official.rig import OfficialRigError, Rig, build_rig, face_or_sentinel

NORMALIZATIONS = ("objaverse", "mixamo", "truebones")
AUTO_FACE = "auto"     # face=: each rig's own pair, the official sentinel where it has none
DEFAULT_CFG = 3.0      # the official sampler's guidance scale
DEFAULT_STEPS = 50     # the official time grid: linspace(0, 1, 50)


class OfficialAnimateError(UnimateError, ValueError):
    """A request a converted model cannot serve (frame count, unsupported option)."""


@dataclasses.dataclass(frozen=True, eq=False)
class PreparedRig:
    """A rig ready for sampling: the official `Rig`, its joint-axis cond (batch of one, padded
    to the model's slots), its `bucket` (the slots its Euler sample integrates) and the asset
    it came from."""

    rig: Rig
    cond: dict
    bucket: int
    asset: object = None

    @property
    def skeleton(self):
        return self.rig.skeleton

    @property
    def num_joints(self) -> int:
        return self.rig.num_joints


def default_normalization(model) -> str:
    """objaverse where the model has those statistics, else the only set it has (the released
    mixamo family ships mixamo statistics alone)."""
    stats = getattr(model, "stats", None) or {}
    if "objaverse" in stats or len(stats) != 1:
        return "objaverse"
    return next(iter(stats))


def check_rig(model, skeleton, fps: float = 30.0, normalization: str | None = None,
              face=None) -> Rig:
    """The canonical rig, or one `OfficialRigError` (joint count outside 5..slots, no facing
    pair, unknown normalization): numpy only, so the CLI calls it before loading the encoder."""
    slots, _, _ = model_limits(model)
    return build_rig(skeleton, fps, getattr(model, "stats", None) or {},
                     normalization or default_normalization(model), slots, face=face)


def _stack(conds: Sequence[dict]) -> dict:
    """Batch-of-one conds -> one batch; caption token rows padded to the longest (mask False)."""
    out = {}
    longest = max(c["caption_tokens"].shape[1] for c in conds)
    for key in conds[0]:
        parts = [c[key] for c in conds]
        if key in ("caption_tokens", "caption_mask"):
            parts = [np.pad(p, [(0, 0), (0, longest - p.shape[1])] + [(0, 0)] * (p.ndim - 2))
                     for p in parts]
        out[key] = np.concatenate(parts, axis=0)
    return out


class OfficialAnimator:
    """Prompts on rigs -> `Animation`s with a converted released model (see the module doc)."""

    def __init__(self, model, text, *, normalization: str | None = None, solver: str = "euler",
                 face=None, source: str = "", foot_lock: bool = False,
                 precision: str | None = None):
        normalization = normalization or default_normalization(model)
        if normalization not in NORMALIZATIONS:
            raise OfficialRigError(f"unknown normalization {normalization!r}; choose from "
                                   f"{', '.join(NORMALIZATIONS)}")
        if precision not in (None, "float32", "bfloat16"):
            raise OfficialAnimateError(f"unknown precision {precision!r} (float32 or bfloat16)")
        if precision and precision != model.config.model.get("dtype", "float32"):
            # The model's compute dtype (params stay float32): one config key of the forward.
            config = model.config.copy_and_resolve_references()
            config.model.dtype = precision
            model = dataclasses.replace(model, config=config)
        self.model = model
        self.text = text
        self.normalization = normalization
        self.solver = solver
        self.face = face    # (right, left) raw names, "none" (sentinel), AUTO_FACE or None
        self.source = source
        self.slots, self.max_depth, self.width = model_limits(model)
        mc = model.config.model
        self.cross_attention = mc.get("text_conditioning", "") == "cross_attention"
        self.foot_lock = bool(foot_lock)
        self.reset()

    # -------------------------------------------------------------- what sample_pairs uses
    def check_frames(self, frames) -> int:
        """The released models generate exactly 60 feature frames."""
        if frames is not None and int(frames) != WINDOW:
            raise OfficialAnimateError(f"frames={frames}: the released models generate {WINDOW} "
                                       "frames (at the rig's model rate, 30 fps for 30/60 fps)")
        return WINDOW

    def prepare(self, asset, face=None) -> PreparedRig:
        """`asset` (`io.RiggedAsset`, `Animation`, or a path) -> `PreparedRig` (names embedded)."""
        t0 = time.perf_counter()
        if hasattr(asset, "skeleton") and hasattr(asset, "animations"):
            skeleton = asset.skeleton
            fps = asset.animations[0].fps if asset.animations else 30.0
        else:
            skeleton, fps = load_asset(asset)
        face = face if face is not None else self.face
        if face == AUTO_FACE:
            face = face_or_sentinel(skeleton)
        rig = check_rig(self.model, skeleton, fps, self.normalization, face)
        names = np.asarray(self.text.embed(list(rig.clean_names)), np.float32)
        if names.shape != (rig.num_joints, self.width):
            raise OfficialRigError(f"the text encoder gives {names.shape[-1]}-wide embeddings; "
                                   f"the model takes {self.width}")
        from unimate_jax.official.forward import COND_KEYS

        # Only what the denoiser reads: the rest (parents, stats rows) is per-rig, not batched.
        cond = {k: v for k, v in rig_conditioning(rig, self.slots, names).items() if k in COND_KEYS}
        self.timings["rig_text"] = time.perf_counter() - t0
        # The Euler samplers integrate the slots up to the chunk's largest rig (rounded as
        # `solver.default_slot_multiple` says): rigs of one bucket share a compiled
        # sampler.
        from unimate_jax.official.sample import trimmed_slots

        bucket = trimmed_slots({"n_joints": [rig.num_joints]}, self.slots)
        return PreparedRig(rig=rig, cond=cond, bucket=bucket, asset=asset)

    def _caption(self, prompt: str) -> dict:
        tokens = self.text.embed_tokens if self.cross_attention else None
        return caption(prompt, self.text.embed, tokens, self.width)

    def generate(self, requests, steps: int | None = None, cfg: float | None = None,
                 batch_size: int = 16) -> list:
        """One `Animation` per `inference.Request` (rig a `PreparedRig`, prompt, seed, sample).

        Noise: standard normal (slots, 12, 60) from numpy's generator seeded (seed, sample).
        Known values (keyframes, editing) are refused: see `check_request`."""
        self.reset()
        out = []
        for start in range(0, len(requests), batch_size):
            part = list(requests[start:start + batch_size])
            # Pad the chunk to batch_size (repeating the last request) so every chunk, the last
            # one included, runs the same compiled sampler.
            pad = batch_size - len(part) if len(requests) > batch_size else 0
            feats = self.sample_features(part + [part[-1]] * pad, steps=steps, cfg=cfg)
            out += self.finish([r.rig for r in part], feats, [r.prompt for r in part])
        return out

    def sample_features(self, requests, known=None, mask=None, *, steps: int | None = None,
                        cfg: float | None = None) -> np.ndarray:
        """(B, slots, 12, 60) normalised features, one sampler call for the B `requests`.

        Without `known`: the animator's solver on the official 50-point grid. With `known` and
        `mask` (each broadcastable to (B, slots, 12, 60)): the official replacement-style Euler
        (`steps` steps on linspace(0, 1, steps + 1); the masked entries set to (1 - t) eps +
        t known at the start and after every step, eps the initial noise)."""
        from unimate_jax.official.sample import replacement_sample, sample

        for r in requests:
            self.check_request(r)
        steps = DEFAULT_STEPS if steps is None else int(steps)
        cfg = DEFAULT_CFG if cfg is None else float(cfg)
        if known is not None and steps < 1:
            raise OfficialAnimateError(f"steps={steps}: at least one Euler step")
        if not cfg >= 1.0:
            raise OfficialAnimateError(f"cfg must be >= 1.0, got {cfg}")
        t0 = time.perf_counter()
        captions = {p: self._caption(p) for p in dict.fromkeys(r.prompt for r in requests)}
        cond = _stack([{**r.rig.cond, **captions[r.prompt]} for r in requests])
        noise = np.stack([np.random.default_rng([int(r.seed) & 0xFFFFFFFF, int(r.sample)])
                          .standard_normal((self.slots, 12, WINDOW)).astype(np.float32)
                          for r in requests])
        t1 = time.perf_counter()
        if known is None:
            x = sample(self.model, cond, noise, cfg_scale=cfg, solver=self.solver, num_steps=steps)
        else:
            x = replacement_sample(self.model, cond, noise, np.broadcast_to(known, noise.shape),
                                   np.broadcast_to(mask, noise.shape), cfg_scale=cfg,
                                   num_steps=steps)
        self.timings["text"] = self.timings.get("text", 0.0) + t1 - t0
        self.timings["sample"] = self.timings.get("sample", 0.0) + time.perf_counter() - t1
        return x

    def finish(self, rigs, feats, names, holds=None) -> list:
        """`official.to_animation` of each clip's features (slots or J, 12, T) on its
        `PreparedRig`, foot locked with `foot_lock` (`post.lock_and_measure` in the asset's
        frame, y up as the official pipeline takes it; `holds`: optional (T, J) bool per clip,
        held entries it must not move)."""
        out = []
        for k, (prepared, x, name) in enumerate(zip(rigs, feats, names)):
            t0 = time.perf_counter()
            clip = to_animation(prepared.rig, x, name=name or "unimate")
            self.timings["decode"] = self.timings.get("decode", 0.0) + time.perf_counter() - t0
            if self.foot_lock:
                clip = self.lock(prepared, clip, None if holds is None else holds[k])
            out.append(clip)
        return out

    def lock(self, prepared: PreparedRig, clip, hold=None):
        """`clip` foot locked (`post.lock_and_measure`, y up), its report appended to
        `last_foot_lock`; hold: optional (T, J) bool of entries it must not move."""
        from unimate_jax.names import standardize
        from unimate_jax.post import lock_and_measure

        clip, report = lock_and_measure(clip, standardize(list(prepared.skeleton.names)), up=1,
                                        hold=hold)
        self.last_foot_lock.append(report)
        self.timings["foot_lock"] = self.timings.get("foot_lock", 0.0) + report.seconds
        return clip

    def reset(self) -> None:
        """Starts a call: its `timings` (seconds by stage) and `last_foot_lock` (one
        `post.FootLockReport` per clip, with foot_lock on) empty."""
        self.timings = {"text": 0.0, "sample": 0.0, "decode": 0.0, "compile": 0.0}
        self.last_foot_lock = []

    @staticmethod
    def check_request(request) -> None:
        if getattr(request, "known", None) is not None:
            raise OfficialAnimateError("keyframes, in-betweening, editing and expansion are not "
                                       "supported for converted models yet")
        if not isinstance(request.rig, PreparedRig):
            raise OfficialAnimateError("the request's rig was not prepared by this animator")

    # -------------------------------------------------------------- held values (replacement)
    def known_features(self, prepared: PreparedRig, animation, start: int = 0) -> np.ndarray:
        """(slots, 12, 60) normalised features of `animation` (on the rig's skeleton) from
        feature frame `start`, as the official loader encodes them (zero padding slots)."""
        from unimate_jax.official.representation import encode

        norm, _ = encode(prepared.rig, animation, start)
        out = np.zeros((self.slots, 12, WINDOW), np.float32)
        out[:prepared.num_joints] = norm[0]
        return out

    def rest_motion(self, prepared: PreparedRig):
        """The rig's rest pose held still for 61 poses (60 feature frames) at its model rate."""
        from unimate_jax.animation import Animation

        skel = prepared.skeleton
        rot = np.zeros((WINDOW + 1, skel.num_joints, 4))
        rot[..., 0] = 1.0
        root = np.broadcast_to(skel.offsets[0], (WINDOW + 1, 3)).copy()
        return Animation(skel, rot, root, float(prepared.rig.fps), name="rest")

    def frame_mask(self, frames: Sequence[int]) -> np.ndarray:
        """(slots, 12, 60) bool: the official in-betweening mask (whole frames held)."""
        bad = [f for f in frames if not 0 <= f < WINDOW]
        if bad:
            raise OfficialAnimateError(f"held frame {bad[0]} is outside the released models' "
                                       f"{WINDOW}-frame window (0..{WINDOW - 1})")
        mask = np.zeros((self.slots, 12, WINDOW), bool)
        mask[:, :, list(frames)] = True
        return mask

    def joint_mask(self, prepared: PreparedRig, keep_joints: Sequence[int]) -> np.ndarray:
        """(slots, 12, 60) bool: the official editing mask (whole joint slots held);
        keep_joints are skeleton indices (the asset's order)."""
        keep = set(int(j) for j in keep_joints)
        mask = np.zeros((self.slots, 12, WINDOW), bool)
        for k, j in enumerate(prepared.rig.order):
            if int(j) in keep:
                mask[k] = True
        return mask

    def generate_held(self, prepared: PreparedRig, prompts, known: np.ndarray, mask: np.ndarray,
                      *, seed: int = 0, samples: int = 1, steps: int | None = None,
                      cfg: float | None = None) -> list:
        """Clips holding `known` where `mask` (both (slots, 12, 60)): the official
        replacement-style Euler (`sample_features`), `samples` per prompt, prompt-major."""
        from unimate_jax.inference.request import Request

        if isinstance(prompts, str):
            prompts = [prompts]
        reqs = [Request(prepared, p, seed, k, WINDOW) for p in prompts for k in range(samples)]
        self.reset()
        x = self.sample_features(reqs, known, mask, steps=steps, cfg=cfg)
        return self.finish([prepared] * len(reqs), x, [r.prompt for r in reqs],
                           [self.hold(prepared, mask)] * len(reqs))

    def hold(self, prepared: PreparedRig, mask: np.ndarray) -> np.ndarray:
        """(60, J) bool in the asset's joint order: joints with a held slot at a frame (slot j
        carries joint j's position and velocity and its parent's rotation, so a held slot also
        holds its parent), what foot locking must leave alone."""
        rig = prepared.rig
        slot = np.asarray(mask, bool)[:rig.num_joints].any(axis=1).T      # (60, J) canonical
        held = slot.copy()
        for c in range(1, rig.num_joints):
            held[:, rig.parents[c]] |= slot[:, c]
        out = np.zeros_like(held)
        out[:, rig.order] = held
        return out

    def animate(self, rig: PreparedRig, prompts, *, frames=None, seed: int = 0,
                steps: int | None = None, cfg: float | None = None, samples: int = 1) -> list:
        """`samples` clips per prompt (prompt-major), as `Animator.animate`."""
        from unimate_jax.inference.request import Request

        frames = self.check_frames(frames)
        if isinstance(prompts, str):
            prompts = [prompts]
        reqs = [Request(rig, p, seed, s, frames) for p in prompts for s in range(samples)]
        return self.generate(reqs, steps=steps, cfg=cfg, batch_size=max(1, len(reqs)))
