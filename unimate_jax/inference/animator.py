"""Rig + prompt -> animation: the one inference path that every generating command uses.

    asset -> standardised names -> facing pair -> canonical rig (y up, unit diameter, rest facing
    +z; `motion.canonicalize`, the function training uses) -> descriptors (cached) -> text
    embeddings (disk cache) -> ONE jitted CFG sampler call per (joint bucket, frames) group
    (prompts x samples x rigs batched, CFG halves in the same forward) -> de-normalise -> decode
    -> back to the asset's own frame (`Canonical.to_source`, the asset's own skeleton).

Determinism: clip k of a request starts from noise drawn by numpy from (seed, k) on the clip's
real joints only, so a clip does not depend on what else shares its batch or on its padding.

Decoding (`decode.decode_clip`, `Animator.decode`) is its own module.

Known values (`Request.known` / `known_mask` / `frame`): entries held on the sampler's linear
path and reproduced exactly by the decoder; the applications (keyframes, in-betweening,
editing, expansion) in `unimate_jax.applications` build them. A chunk without any runs the
plain sampler; a chunk with some passes all-False masks for the others (one compile each).

Foot locking (`Animator(foot_lock=True)`, `--foot-lock`): each decoded clip goes through
`post.lock_and_measure` in the canonical frame (y up, after the ground clamp, before
`to_source`) with the rig's standardised names; held entries are skipped (`hold` =
`known_mask`: a foot is not locked where its IK chain holds a known value, and ramps back in
around it), so held values stay bit-exact. `Animator.last_foot_lock` keeps one
`post.FootLockReport` per clip of the last call (contact joints, segments, Skate / Slide before
and after, time).

    from unimate_jax.inference import Animator
    animator = Animator.load()                                # the bundled default model
    clips = animator.animate("rig.glb", ["a dog walks forward"], samples=2)
"""
from __future__ import annotations

import copy
import os
import time
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from unimate_jax import io, motion, names
from unimate_jax.animation import Animation
from unimate_jax.data.batch import build_skeleton_batch, joint_bucket
from unimate_jax.inference import model_file
from unimate_jax.inference.decode import decode_clip
from unimate_jax.inference.request import AnimateError, Request, Rig
from unimate_jax.model.tadit import TADiT
from unimate_jax.sampling import make_sampler
from unimate_jax.skeleton import Skeleton, descriptors
from unimate_jax.text.hashing import fit_text
from unimate_jax.text.source import text_interface

# Compute dtypes of the sampler (`model.dtype`): bfloat16 runs the matmuls with bf16 operands and
# float32 accumulation (several times faster on CPUs with AMX and on GPUs; outputs differ at the
# bf16 rounding level, docs/performance.md).
PRECISIONS = ("float32", "bfloat16")


def clip_noise(seed: int, sample: int, frames: int, joints: int, bucket: int) -> np.ndarray:
    """(T, bucket, 12) float32 x0 of one clip: N(0, 1) on its real joints, zero on padding."""
    out = np.zeros((frames, bucket, 12), np.float32)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, int(sample), 0xA417])
    out[:, :joints] = rng.standard_normal((frames, joints, 12), dtype=np.float32)
    return out


def _check_known(request: Request, index: int, t: int) -> None:
    """AnimateError unless a request's known values and mask have the clip's shapes."""
    if request.known is None and request.known_mask is None:
        return
    j = request.rig.num_joints
    if request.known is None or request.known_mask is None:
        raise AnimateError(f"request {index}: known values need both `known` and `known_mask`")
    known, mask = np.asarray(request.known), np.asarray(request.known_mask)
    if known.shape != (t, j, 12) or mask.shape != (t, j):
        raise AnimateError(f"request {index}: known values of shape {known.shape} and mask "
                           f"{mask.shape}; the clip needs ({t}, {j}, 12) and ({t}, {j})")
    if not np.all(np.isfinite(known)):
        raise AnimateError(f"request {index}: known values contain NaN or inf")


def _known_arrays(requests, frames: int, bucket: int) -> tuple[np.ndarray, np.ndarray]:
    """(B, T, bucket, 12) float32 known values and (B, T, bucket) mask, all-False for requests
    without known values and on padded joints."""
    values = np.zeros((len(requests), frames, bucket, 12), np.float32)
    mask = np.zeros((len(requests), frames, bucket), bool)
    for n, r in enumerate(requests):
        if r.known is not None:
            j = r.rig.num_joints
            values[n, :, :j] = r.known
            mask[n, :, :j] = np.asarray(r.known_mask, bool)
    return values, mask


class Animator:
    """A loaded model + its jitted sampler; `animate` turns rigs and prompts into clips.

    Attributes:
      model_file: the `model_file.ModelFile` (EMA params, stats, config).
      root_trajectory: one of `motion.ROOT_TRAJECTORIES` (`motion.root_trajectory`); default
        config.sampling.root_trajectory, else "fused".
      ground_clamp: raise the root where a joint would go below the rest floor
        (`post.clamp_to_ground`; on by default).
      foot_lock: lock planted feet of every decoded clip (`post.foot_lock`; off by default).
      precision: the compute dtype, one of PRECISIONS (None: the model file's, float32).
      last_foot_lock: one `post.FootLockReport` per clip of the last `generate` (request
        order; a chain's report per sample pools its segments); empty with foot_lock off.
      timings: seconds per stage of the last call (rig, text, compile, sample, decode, and
        foot_lock when on; decode excludes it).
      progress: None, or a function of one string called after every sampler call of
        `generate` (and every window of a windowed application) with a line such as "sampled 3
        clips of 60 frames in 8.1 s" (the commands print it to stderr with the elapsed time).
    """

    def __init__(self, model_file, *, root_trajectory=None, ground_clamp: bool = True,
                 foot_lock: bool = False, precision: str | None = None):
        self.model_file = model_file
        self.config = model_file.config
        if precision is not None:  # the compute dtype only; params stay float32
            if precision not in PRECISIONS:
                raise AnimateError(f"precision {precision!r}; expected one of {', '.join(PRECISIONS)}")
            self.config = copy.deepcopy(model_file.config)
            self.config.model.dtype = precision
        self.stats = model_file.stats
        self.model = TADiT(self.config.model)
        self.params = jax.device_put(model_file.params)
        self._sample = make_sampler(self.model, self.config)
        self._compiled: dict = {}
        self._text = None
        self.timings: dict[str, float] = {}
        # How decoding builds the root path (`motion.root_trajectory`); see docs/animate.md.
        self.root_trajectory = root_trajectory or self.config.sampling.get("root_trajectory", "fused")
        if self.root_trajectory not in motion.ROOT_TRAJECTORIES:
            raise AnimateError(f"root trajectory {self.root_trajectory!r}; expected one of "
                               f"{', '.join(motion.ROOT_TRAJECTORIES)}")
        self.ground_clamp = bool(ground_clamp)  # `post.clamp_to_ground` in the canonical frame
        self.foot_lock = bool(foot_lock)  # `post.foot_lock` in the canonical frame, after the clamp
        self.last_foot_lock: list = []
        self.progress = None

    @classmethod
    def load(cls, checkpoint=None, **kw) -> "Animator":
        """None: the bundled default model; a path: a model file written by `unimate export`; a
        `ModelFile` (a training workdir: `Animator(train.export.from_workdir(workdir))`)."""
        return cls(model_file.resolve(checkpoint), **kw)

    # ------------------------------------------------------------------ host-side preparation
    @property
    def text(self):
        """The frozen text encoder behind a disk cache (built on first use: it loads weights)."""
        if self._text is None:  # the trainer's text source: same encoder, width check and cache
            self._text = text_interface(self.config)
        return self._text

    @property
    def window(self) -> int:
        """Frames the model was trained on (one sampler window; longer clips chain windows)."""
        return int(self.config.model.num_frames)

    def report(self, line: str) -> None:
        """Hands one progress line to `progress` (nothing when it is None)."""
        if self.progress is not None:
            self.progress(line)

    @property
    def max_joints(self) -> int:
        return int(max(self.config.model.joint_buckets))

    def prepare(self, asset, up_axis: str = "y") -> Rig:
        """A `Rig` from a path (.bvh/.glb/.gltf/.fbx), an `io.RiggedAsset`, an `Animation` or a
        `Skeleton` (source frame)."""
        if isinstance(asset, (str, os.PathLike)):
            asset = io.load(asset)
        skel = asset if isinstance(asset, Skeleton) else asset.skeleton
        j = skel.num_joints
        if j > self.max_joints:
            raise AnimateError(f"the rig has {j} joints; this model supports at most "
                               f"{self.max_joints} (model.joint_buckets)")
        if j < 2:
            raise AnimateError("the rig has a single joint; nothing to animate")
        std = tuple(names.standardize(skel.names))
        pair = names.facing_pair(std, skel.names)
        identity = np.zeros((1, j, 4))
        identity[..., 0] = 1.0
        rest = Animation(skel, identity, skel.offsets[:1].copy(), 30.0)
        can = motion.canonicalize(rest, pair, up_axis=up_axis)
        desc = descriptors(can.animation.skeleton, int(self.config.model.m), std)
        emb = np.asarray(self.text.embed(list(std)), np.float32)
        bucket = joint_bucket(j, tuple(self.config.model.joint_buckets))
        return Rig(skel, std, pair, can, desc, emb, bucket,
                   asset if not isinstance(asset, (Skeleton, Animation)) else None)

    def _check_prompt(self, prompt) -> str:
        if not isinstance(prompt, str) or not prompt.strip():
            raise AnimateError(f"empty prompt {prompt!r}: describe the motion, e.g. 'walks forward'")
        limit = int(self.config.data.get("text_length", 32))
        n = self.text.token_count(prompt)
        if n > limit:
            raise AnimateError(f"the prompt has {n} tokens; the model reads at most {limit} "
                               f"(shorten it): {prompt[:60]!r}...")
        return prompt.strip()

    def check_frames(self, frames) -> int:
        """The clip length for `frames` (None: the model's), or AnimateError outside [2, 4 T]."""
        t = int(self.config.model.num_frames if frames is None else frames)
        most = 4 * int(self.config.model.num_frames)
        if not 2 <= t <= most:
            raise AnimateError(f"frames must be in [2, {most}] for this model "
                               f"(trained on {self.config.model.num_frames}), got {t}")
        return t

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
        mc = self.config.model
        steps = int(steps or self.config.sampling.num_steps)
        if steps < 1:
            raise AnimateError(f"steps must be >= 1, got {steps}")
        cfg = float(self.config.sampling.cfg_scale if cfg is None else cfg)
        if not np.isfinite(cfg):
            raise AnimateError(f"cfg must be a finite number, got {cfg}")
        timings = dict(text=0.0, compile=0.0, sample=0.0, decode=0.0)
        if self.foot_lock:
            timings["foot_lock"] = 0.0
        t0 = time.perf_counter()
        prompts = {r.prompt: self._check_prompt(r.prompt) for r in requests}
        tokens, tmask = self.text.encode(list(dict.fromkeys(prompts.values())))
        tokens, tmask = fit_text(np.asarray(tokens, np.float32), np.asarray(tmask, bool),
                                  int(self.config.data.get("text_length", 32)))
        row_of = {p: i for i, p in enumerate(dict.fromkeys(prompts.values()))}
        timings["text"] = time.perf_counter() - t0

        groups: dict[tuple, list[int]] = {}
        for i, r in enumerate(requests):
            t = self.check_frames(r.frames)
            _check_known(r, i, t)
            groups.setdefault((r.rig.bucket, t), []).append(i)
        out: list = [None] * len(requests)
        locks: list = [None] * len(requests)
        calls = sum(-(-len(m) // (batch_size or len(m))) for m in groups.values())
        call = 0
        for (bucket, t), members in groups.items():
            size = batch_size or len(members)
            for start in range(0, len(members), size):
                call += 1
                t_call = time.perf_counter()
                chunk = members[start:start + size]
                padded = min(size, 1 << (len(chunk) - 1).bit_length())  # no-op for a full chunk
                rows = chunk + [chunk[-1]] * (padded - len(chunk))
                reqs = [requests[i] for i in rows]
                skel = build_skeleton_batch([r.rig.descriptors for r in reqs],
                                            [r.rig.name_embeddings for r in reqs], bucket,
                                            max_hops=int(mc.max_hops), max_depth=int(mc.max_depth))
                k = [row_of[prompts[r.prompt]] for r in reqs]
                noise = np.stack([clip_noise(r.seed, r.sample, t, r.rig.num_joints, bucket) for r in reqs])
                args = (skel, tokens[k], tmask[k], np.ones((len(reqs), t), bool), noise)
                if any(r.known is not None for r in reqs):  # the known-values variant, only here
                    args += _known_arrays(reqs, t, bucket)
                x = self._run(args, steps, cfg, timings)
                t1 = time.perf_counter()
                for n, i in enumerate(chunk):
                    out[i], locks[i] = self.decode(x[n], requests[i])
                    if locks[i] is not None:
                        timings["foot_lock"] += locks[i].seconds
                        timings["decode"] -= locks[i].seconds
                timings["decode"] += time.perf_counter() - t1
                if self.progress is not None:
                    self.report((f"{label}: " if label else "") + f"sampled {len(chunk)} clip"
                                + ("s" if len(chunk) > 1 else "") + f" of {t} frames"
                                + (f" (call {call}/{calls})" if calls > 1 else "")
                                + f" in {time.perf_counter() - t_call:.1f} s")
        self.timings = timings
        self.last_foot_lock = locks if self.foot_lock else []
        return out

    def _run(self, args, steps: int, cfg: float, timings: dict) -> np.ndarray:
        skel, tokens, tmask, fmask, noise, *known = args
        known_values, known_mask = known or (None, None)
        call = (self.params, jax.random.key(0), skel, tokens, tmask, fmask, known_values,
                known_mask, jnp.asarray(cfg, jnp.float32), noise)
        key = (noise.shape, tokens.shape, steps, bool(known))
        t0 = time.perf_counter()
        if key not in self._compiled:
            self._compiled[key] = self._sample.jitted.lower(*call, num_steps=steps).compile()
        t1 = time.perf_counter()
        x = np.asarray(self._compiled[key](*call))
        timings["compile"] += t1 - t0
        timings["sample"] += time.perf_counter() - t1
        return x

    def compiled_shapes(self) -> set:
        """(noise shape (B, T, J, 12), token shape (B, L, D), steps, with known values) of every
        sampler compiled so far: one per batch shape a `generate` call ran."""
        return set(self._compiled)

    def decode(self, x: np.ndarray, request: Request):
        """(source-frame clip, `post.FootLockReport` or None) of one sampler output x (T, J', 12)
        in the normalised feature space (J' >= the rig's joints): `decode.decode_clip` with this
        Animator's stats, root trajectory, ground clamp and foot locking."""
        return decode_clip(x, request, self.stats, root_trajectory=self.root_trajectory,
                           ground_clamp=self.ground_clamp, foot_lock=self.foot_lock)

    def animate(self, asset, prompts, *, frames=None, seed: int = 0, steps=None, cfg=None,
                samples: int = 1) -> list:
        """`samples` clips per prompt on one rig, prompt-major: [p0 s0, p0 s1, ..., p1 s0, ...].

        Args:
          asset: a path, `io.RiggedAsset`, `Animation` or `Skeleton` (or a prepared `Rig`).
          prompts: a string or a list of strings.
          frames: clip length (default: the model's, 60 at 30 fps).
          seed: base seed; sample k of every prompt uses noise drawn from (seed, k).
          steps, cfg: Euler steps and CFG scale (default: config.sampling).
        Returns:
          `Animation`s in the asset's own frame: its axes, units, rest pose, joint order and
          raw names, at 30 fps.
        """
        if samples < 1:
            raise AnimateError(f"samples must be >= 1, got {samples}")
        t0 = time.perf_counter()
        rig = asset if isinstance(asset, Rig) else self.prepare(asset)
        rig_time = time.perf_counter() - t0
        prompts = [prompts] if isinstance(prompts, str) else list(prompts)
        if not prompts:
            raise AnimateError("no prompt given")
        reqs = [Request(rig, p, seed, k, self.check_frames(frames)) for p in prompts for k in range(samples)]
        clips = self.generate(reqs, steps=steps, cfg=cfg)
        self.timings = {"rig": rig_time, **self.timings}
        return clips
