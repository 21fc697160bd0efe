"""The released family behind the family interface (`unimate_jax.family`): a converted released
model wherever the `inference.Animator` runs (animate, sample, evaluate, the applications).

    family = ReleasedFamily(official.load(path), FlanT5.load(dir, width=768),
                            normalization="objaverse", solver="euler")
    animator = Animator(family)
    rig = animator.prepare(asset)                  # canonical rig + joint-axis conditioning
    clips = animator.animate(rig, prompts, seed=0, samples=1)   # -> [Animation] on the asset

Path: rig -> `official.condition`'s entries (joint names embedded once per rig, padded to the
model's slots) -> one batched `official.sample` per chunk (the Euler samplers integrate the
slots up to the chunk's largest rig, exactly on CPU and rounded up to 8 on accelerators,
`solver.default_slot_multiple`: the rig's `bucket`; rigs of one bucket share a
compiled sampler) -> `official.to_animation` in the asset's frame, units and joint order ->
with foot locking, `post.lock_and_measure` (the asset's frame is y up, as the official pipeline
takes every asset). `precision="bfloat16"` runs the denoiser's compute in bfloat16
(the model config's `dtype`; params stay float32; refused with dopri5, `solver.check_method`).
The released models generate 60 feature frames at the rig's model rate (30 fps for 30/60/120
fps sources); the flow starts from seeded Gaussian noise in (slots, 12, 60).

Held values (keyframes, in-betweening, editing, expansion windows): `Request.known` and
`known_mask` in the official layout, (slots, 12, 60) normalised features and bools
(`known_features`, `frame_mask`, `joint_mask`, `held_requests`): a batch with any runs the
official replacement-style Euler (`official.sample.replacement_sample`).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Sequence

import numpy as np

from unimate_jax.animation import Animation
from unimate_jax.errors import UnimateError
from unimate_jax.family.request import Request
from unimate_jax.names import standardize
from unimate_jax.official.condition import caption, load_asset, model_limits, rig_conditioning
from unimate_jax.official.forward import COND_KEYS
from unimate_jax.official.representation import WINDOW, encode, to_animation
from unimate_jax.official.rig import OfficialRigError, Rig, build_rig, face_or_sentinel
from unimate_jax.official.sample import replacement_sample, sample, trimmed_slots
from unimate_jax.post import lock_and_measure
from unimate_jax.solver import check_method

NORMALIZATIONS = ("objaverse", "mixamo", "truebones")
AUTO_FACE = "auto"     # face=: each rig's own pair, the official sentinel where it has none
DEFAULT_CFG = 3.0      # the official sampler's guidance scale
DEFAULT_STEPS = 50     # the official time grid: linspace(0, 1, 50)


class ReleasedAnimateError(UnimateError, ValueError):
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


class ReleasedFamily:
    """A converted released model (`OfficialModel`) + its text encoder, as a model family.

    normalization: which of the model's statistics normalise rigs (`NORMALIZATIONS`); solver:
    "euler" (the 50-point official grid) or "dopri5"; face: (right, left) raw names, "none"
    (the official sentinel), AUTO_FACE (each rig's pair, else the sentinel) or None (the
    rule); precision: None, "float32" or "bfloat16" (the denoiser's compute dtype)."""

    name = "released"
    default_steps = DEFAULT_STEPS
    default_cfg = DEFAULT_CFG
    window = WINDOW

    def __init__(self, model, text, *, normalization: str | None = None, solver: str = "euler",
                 face=None, source: str = "", precision: str | None = None):
        normalization = normalization or default_normalization(model)
        if normalization not in NORMALIZATIONS:
            raise OfficialRigError(f"unknown normalization {normalization!r}; choose from "
                                   f"{', '.join(NORMALIZATIONS)}")
        if precision not in (None, "float32", "bfloat16"):
            raise ReleasedAnimateError(f"unknown precision {precision!r} (float32 or bfloat16)")
        check_method(solver, precision=precision)
        if precision and precision != model.config.model.get("dtype", "float32"):
            # The model's compute dtype (params stay float32): one config key of the forward.
            config = model.config.copy_and_resolve_references()
            config.model.dtype = precision
            model = dataclasses.replace(model, config=config)
        self.model = model
        self.text = text
        self.normalization = normalization
        self.solver = solver
        self.face = face
        self.source = source
        self.slots, self.max_depth, self.width = model_limits(model)
        self.cross_attention = model.config.model.get("text_conditioning", "") == "cross_attention"

    @property
    def max_joints(self) -> int:
        return int(self.slots)

    # -------------------------------------------------------------- requests
    def check_frames(self, frames) -> int:
        """The released models generate exactly 60 feature frames."""
        if frames is not None and int(frames) != WINDOW:
            raise ReleasedAnimateError(f"frames={frames}: the released models generate {WINDOW} "
                                       "frames (at the rig's model rate, 30 fps for 30/60 fps)")
        return WINDOW

    @staticmethod
    def check_prompt(prompt) -> str:
        """The prompt as given; "" is the release's empty caption (its `caption` embeds it)."""
        if not isinstance(prompt, str):
            raise ReleasedAnimateError(f"prompt {prompt!r}: expected text")
        return prompt

    def check_request(self, request, frames: int) -> None:
        if not isinstance(request.rig, PreparedRig):
            raise ReleasedAnimateError("the request's rig was not prepared by this family")
        if (request.known is None) != (request.known_mask is None):
            raise ReleasedAnimateError("held values need both `known` and `known_mask`")
        if request.known is not None:
            shape = (self.slots, 12, WINDOW)
            if np.shape(request.known) != shape or np.shape(request.known_mask) != shape:
                raise ReleasedAnimateError(f"held values of shape {np.shape(request.known)} and "
                                           f"mask {np.shape(request.known_mask)}; the released "
                                           f"layout is {shape}")
            if not np.all(np.isfinite(request.known)):
                raise ReleasedAnimateError("held values contain NaN or inf")

    # -------------------------------------------------------------- rig preparation
    def prepare(self, asset, face=None) -> PreparedRig:
        """`asset` (`io.RiggedAsset`, `Animation`, or a path) -> `PreparedRig` (names embedded)."""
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
        # Only what the denoiser reads: the rest (parents, stats rows) is per-rig, not batched.
        cond = {k: v for k, v in rig_conditioning(rig, self.slots, names).items() if k in COND_KEYS}
        # The Euler samplers integrate the slots up to the chunk's largest rig (rounded as
        # `solver.default_slot_multiple` says): rigs of one bucket share a compiled sampler.
        bucket = trimmed_slots({"n_joints": [rig.num_joints]}, self.slots)
        return PreparedRig(rig=rig, cond=cond, bucket=bucket, asset=asset)

    # -------------------------------------------------------------- sampling
    def encode_prompts(self, prompts: dict) -> dict:
        """{request prompt: caption conditioning (batch of one)}."""
        tokens = self.text.embed_tokens if self.cross_attention else None
        return {p: caption(q, self.text.embed, tokens, self.width) for p, q in prompts.items()}

    def sample(self, requests, text: dict, frames: int, steps: int, cfg: float):
        """(x (B, slots, 12, 60) normalised features, info) for one chunk of `requests`.

        Noise: standard normal (slots, 12, 60) from numpy's generator seeded (seed, sample).
        Without held values: the family's solver on the official `steps`-point grid; with some
        (the others all-False): the official replacement-style Euler (`steps` steps on
        linspace(0, 1, steps + 1))."""
        if not cfg >= 1.0:
            raise ReleasedAnimateError(f"cfg must be >= 1.0, got {cfg}")
        cond = _stack([{**r.rig.cond, **text[r.prompt]} for r in requests])
        noise = np.stack([np.random.default_rng([int(r.seed) & 0xFFFFFFFF, int(r.sample)])
                          .standard_normal((self.slots, 12, WINDOW)).astype(np.float32)
                          for r in requests])
        t0 = time.perf_counter()
        if any(r.known is not None for r in requests):
            shape = (self.slots, 12, WINDOW)
            known = np.stack([np.zeros(shape, np.float32) if r.known is None else r.known
                              for r in requests])
            mask = np.stack([np.zeros(shape, bool) if r.known_mask is None else r.known_mask
                             for r in requests])
            x = replacement_sample(self.model, cond, noise, known, mask, cfg_scale=cfg,
                                   num_steps=steps)
            nfe = steps
        else:
            if steps < 2:
                raise ReleasedAnimateError(f"steps={steps}: the official grid needs at least 2 points")
            x, info = sample(self.model, cond, noise, cfg_scale=cfg, solver=self.solver,
                             num_steps=steps, return_info=True)
            nfe = info["nfe"]
        return x, {"sample": time.perf_counter() - t0, "nfe": nfe}

    def decode(self, x, request, foot_lock: bool = False):
        """(`official.to_animation` of features x (slots or J, 12, T) on the request's rig,
        `post.FootLockReport` or None): foot locked in the asset's frame (y up, as the official
        pipeline takes it), the held entries left alone."""
        clip = to_animation(request.rig.rig, x, name=request.prompt or "unimate")
        if not foot_lock:
            return clip, None
        hold = None if request.known_mask is None else self.hold(request.rig, request.known_mask)
        return self.lock(request.rig, clip, hold)

    def lock(self, prepared: PreparedRig, clip, hold=None):
        """(clip foot locked by `post.lock_and_measure` (y up), its report); hold: optional
        (T, J) bool of entries it must not move."""
        return lock_and_measure(clip, standardize(list(prepared.skeleton.names)), up=1, hold=hold)

    # -------------------------------------------------------------- held values (replacement)
    def known_features(self, prepared: PreparedRig, animation, start: int = 0) -> np.ndarray:
        """(slots, 12, 60) normalised features of `animation` (on the rig's skeleton) from
        feature frame `start`, as the official loader encodes them (zero padding slots)."""
        norm, _ = encode(prepared.rig, animation, start)
        out = np.zeros((self.slots, 12, WINDOW), np.float32)
        out[:prepared.num_joints] = norm[0]
        return out

    @staticmethod
    def rest_motion(prepared: PreparedRig):
        """The rig's rest pose held still for 61 poses (60 feature frames) at its model rate."""
        skel = prepared.skeleton
        rot = np.zeros((WINDOW + 1, skel.num_joints, 4))
        rot[..., 0] = 1.0
        root = np.broadcast_to(skel.offsets[0], (WINDOW + 1, 3)).copy()
        return Animation(skel, rot, root, float(prepared.rig.fps), name="rest")

    def frame_mask(self, frames: Sequence[int]) -> np.ndarray:
        """(slots, 12, 60) bool: the official in-betweening mask (whole frames held)."""
        bad = [f for f in frames if not 0 <= f < WINDOW]
        if bad:
            raise ReleasedAnimateError(f"held frame {bad[0]} is outside the released models' "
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

    @staticmethod
    def held_requests(prepared: PreparedRig, prompts, known: np.ndarray, mask: np.ndarray, *,
                      seed: int = 0, samples: int = 1) -> list:
        """Requests holding `known` where `mask` (both (slots, 12, 60)), `samples` per prompt,
        prompt-major, for `Animator.generate`."""
        if isinstance(prompts, str):
            prompts = [prompts]
        return [Request(prepared, p, seed, k, WINDOW, known=known, known_mask=mask)
                for p in prompts for k in range(samples)]

    @staticmethod
    def hold(prepared: PreparedRig, mask: np.ndarray) -> np.ndarray:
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
