"""Training input pipeline: balanced sampling -> augmentation -> crop/pad -> padded host batches.

`make_loader(dataset, config, seed=...)` returns a `Loader`, an iterator of `data.batch.Batch`
pytrees of host numpy arrays:

- `motion.x1` (B, T, J, 12) float32, features normalised by `dataset.stats` (zeros on padding);
  `motion.frame_mask` (B, T); `motion.text_tokens` (B, L, Dt) and `motion.text_mask` (B, L),
  the token states of one random caption per clip, cropped/padded to L = `config.text_length`;
- `skeleton` a `SkeletonBatch` (descriptors of the possibly augmented skeletons, name embeddings
  of their standardised joint names).

Determinism: the batch at step k is a pure function of (seed, k, process split). Clip indices come
from `BalancedSampler`; every clip of the global batch gets its own Generator seeded by
(seed, k, global slot), which drives its augmentation, crop window and caption. So restarting at
`start_step=k` (or `restore(state())`) reproduces the uninterrupted stream, and the per-process
batches of P processes concatenate to exactly the single-process batch.

Per clip: crop a random T-frame window (clips of at most T frames are kept whole), augment the
window (`augment.augment_features`, which re-canonicalises what it changes), else re-canonicalise
a window that does not start at frame 0 (first root at the origin, first facing along +z, as
at inference), then zero-pad to T frames with the frame mask.

Shapes: T = `config.num_frames` always. J is the
joint bucket (`config.joint_buckets`) of the largest skeleton the global batch can produce: the
source joint counts plus the most joints `add_joints` may insert. The bound is computed from the
global batch's indices alone, so every process pads to the same J without seeing the other
processes' augmentations, as `jax.make_array_from_process_local_data` requires.

An augmented clip that fails the self-consistency check is replaced by its un-augmented version
(counted in `Loader.stats["rejected"]`) rather than by another clip, which keeps the sampled batch
composition, and therefore resumption and the process split, independent of augmentation outcomes.

Text: any object with `encode(texts) -> (tokens (N, L', D), mask (N, L'))` and
`embed(texts) -> (N, D)` (`text.EmbeddingCache` and `text.TextEncoder` have both). Without one, the
loader uses `HashingTextEncoder`, a deterministic bag-of-words encoder for CPU-scale experiments.
"""
from __future__ import annotations

import threading

import ml_collections
import numpy as np

from unimate_jax import motion
from unimate_jax.data import augment as augment_lib
from unimate_jax.data.buckets import DEFAULT_JOINT_BUCKETS, joint_bucket
from unimate_jax.data.sampler import BalancedSampler
from unimate_jax.errors import UnimateError
from unimate_jax.skeleton import descriptors
from unimate_jax.text.hashing import HashingTextEncoder, fit_text


class LoaderError(UnimateError, ValueError):
    """A dataset or config the loader cannot use (no clips, no captions, bad sizes)."""


def settings_config():
    """The loader's own settings (a training config's `data` section holds them, see
    `train.config.data_config`); `augment` holds `augment.default_config()`."""
    return ml_collections.ConfigDict(dict(
        num_frames=60,
        text_length=32,
        text_dim=32,  # width of the fallback HashingTextEncoder (match model text/name dims)
        alpha=0.5,
        augment_enabled=True,
        augment=augment_lib.default_config(),
        canonicalize_windows=True,
        prefetch=0,  # grain reader threads; 0 = build batches in the calling thread
    ))


def default_config(*, global_batch_size: int = 8, joint_buckets=DEFAULT_JOINT_BUCKETS, m: int = 8,
                   max_hops: int = 32, max_depth: int = 32):
    """`settings_config()` plus the sizes the loader builds batches at: the global batch, the
    joint buckets and the descriptor sizes (a trainer passes its `train` and `model` values)."""
    config = settings_config()
    config.update(dict(global_batch_size=int(global_batch_size), joint_buckets=tuple(joint_buckets), m=int(m),
                       max_hops=int(max_hops), max_depth=int(max_depth)))
    return config


# --------------------------------------------------------------------------- text
def _text_interface(text, dim: int = 32):
    if text is None:
        return HashingTextEncoder(dim)
    if hasattr(text, "encode") and hasattr(text, "embed"):
        return text  # HashingTextEncoder, text.TextEncoder, text.EmbeddingCache
    raise LoaderError(f"text_cache {type(text).__name__} has no encode/embed methods "
                      f"(use a text.EmbeddingCache, a text.TextEncoder or HashingTextEncoder)")


# --------------------------------------------------------------------------- dataset access
def _per_clip(dataset, attr: str, record_field: str) -> list:
    """A per-clip list from `dataset.<attr>` when it has one entry per clip, else the records."""
    values = getattr(dataset, attr, None)
    if values is not None and not isinstance(values, (str, bytes)) and len(values) == len(dataset):
        return list(values)
    out = []
    for i in range(len(dataset)):
        v = getattr(dataset[i], record_field)
        out.append(v.num_joints if record_field == "skeleton" else v)
    return out


def crop_window(features: np.ndarray, num_frames: int, rng: np.random.Generator):
    """A random window of at most T frames of a (L, J, 12) clip: (window, start frame)."""
    length = features.shape[0]
    if length <= num_frames:
        return features, 0
    start = int(rng.integers(0, length - num_frames + 1))
    return features[start:start + num_frames], start


def pad_frames(features: np.ndarray, num_frames: int):
    """(L <= T, J, 12) -> zero-padded (T, J, 12) and its frame mask (T,) bool."""
    out = np.zeros((num_frames,) + features.shape[1:], np.float32)
    out[: features.shape[0]] = features
    mask = np.zeros(num_frames, bool)
    mask[: features.shape[0]] = True
    return out, mask


def recanonicalize(features: np.ndarray, skeleton, facing, fps: float = 30.0) -> np.ndarray:
    """Features of a cropped window re-expressed with its first root at the origin facing +z."""
    anim = motion.decode(features, skeleton, fps=fps)
    can = motion.canonicalize(anim, augment_lib.as_facing_pair(facing), fps=fps)
    return motion.encode(can.animation, can.facing, canonical=False).astype(np.float32)


# --------------------------------------------------------------------------- the loader
class Loader:
    """Iterator of padded `Batch`es; see the module docstring. Build with `make_loader`."""

    def __init__(self, dataset, config, *, seed: int, process_index: int = 0,
                 process_count: int = 1, text_cache=None, start_step: int = 0):
        if len(dataset) == 0:
            raise LoaderError("dataset has no clips")
        self.dataset = dataset
        self.config = config
        self.seed = int(seed)
        self.text = _text_interface(text_cache, int(config.get("text_dim", 32)))
        self.sampler = BalancedSampler(
            _per_clip(dataset, "skeleton_types", "skeleton_type"), config.global_batch_size,
            seed=self.seed, alpha=config.alpha, process_index=process_index,
            process_count=process_count)
        self._joint_counts = np.asarray(_per_clip(dataset, "num_joints", "skeleton"), np.int64)
        # Joint addition may not outgrow the largest bucket.
        self._augment_config = config.augment.copy_and_resolve_references()
        self._augment_config.max_joints = min(int(config.augment.max_joints),
                                              max(config.joint_buckets))
        self.stats = {"rejected": 0, "augmented": 0}
        self._names_memo: dict[tuple, np.ndarray] = {}
        self._lock = threading.Lock()
        self._step = int(start_step)
        self._iter = None

    # ---------------------------------------------------------------- deterministic pieces
    def joint_bucket(self, step: int) -> int:
        """Padded joint count of `step`: bucket of the global batch's largest possible skeleton."""
        cfg = self.config
        most = int(self._joint_counts[self.sampler.global_indices(step)].max())
        a = self._augment_config
        if cfg.augment_enabled and a.p_add > 0:
            most = min(most + int(np.ceil(a.add_max_fraction * most)), max(most, a.max_joints))
        return joint_bucket(most, tuple(cfg.joint_buckets))

    def clip_rng(self, step: int, slot: int) -> np.random.Generator:
        """The Generator of global slot `slot` at `step` (augmentation, window, caption)."""
        return np.random.default_rng((self.seed, int(step), int(slot), 0x5EED))

    def _name_embeddings(self, standard_names: tuple) -> np.ndarray:
        hit = self._names_memo.get(standard_names)
        if hit is None:
            hit = np.asarray(self.text.embed(list(standard_names)), np.float32)
            with self._lock:
                if len(self._names_memo) > 4096:
                    self._names_memo.clear()
                self._names_memo[standard_names] = hit
        return hit

    def _clip(self, index: int, step: int, slot: int):
        cfg = self.config
        record = self.dataset[int(index)]
        rng = self.clip_rng(step, slot)
        skel, std, feats, facing = (record.skeleton, tuple(record.standard_names),
                                    np.asarray(record.features, np.float32), record.facing)
        # Crop first: augmentation and re-canonicalisation then only touch the T frames used.
        feats, start = crop_window(feats, cfg.num_frames, rng)
        augmented = False
        if cfg.augment_enabled:
            try:
                out = augment_lib.augment_features(skel, std, facing, feats, rng,
                                                   self._augment_config, with_facing=True)
            except augment_lib.AugmentationRejected:
                with self._lock:
                    self.stats["rejected"] += 1
            else:
                augmented = out[0] is not skel
                if augmented:
                    with self._lock:
                        self.stats["augmented"] += 1
                skel, std, feats, facing = out[0], out[1], np.asarray(out[2], np.float32), out[3]
        if start > 0 and cfg.canonicalize_windows and not augmented:  # augment re-canonicalises
            feats = recanonicalize(feats, skel, facing, cfg.augment.get("fps", 30.0))
        window, frame_mask = pad_frames(feats, cfg.num_frames)
        captions = tuple(record.captions)
        if not captions:
            raise LoaderError(f"clip {getattr(record, 'clip_id', index)!r} has no captions")
        caption = captions[int(rng.integers(len(captions)))]
        desc = descriptors(skel, cfg.m, std)
        return window, frame_mask, caption, desc, self._name_embeddings(std)

    def batch_at(self, step: int):
        """The `Batch` this process loads at `step` (pure function of seed, step, split)."""
        # Imported here, not at the top: data.batch imports Flax (JAX), and configs import this
        # module (through train.config) without JAX.
        from unimate_jax.data.batch import Batch, MotionBatch, build_skeleton_batch

        cfg = self.config
        jb = self.joint_bucket(step)
        first_slot = self.sampler.slots().start
        clips = [self._clip(i, step, first_slot + r) for r, i in enumerate(self.sampler[step])]
        b, t = len(clips), cfg.num_frames
        x1 = np.zeros((b, t, jb, 12), np.float32)
        frame_mask = np.zeros((b, t), bool)
        for r, (window, mask, _, desc, _) in enumerate(clips):
            x1[r, :, : desc.num_joints] = self.dataset.stats.normalize(window)
            x1[r] *= mask[:, None, None]
            frame_mask[r] = mask
        tokens, tmask = self.text.encode([c[2] for c in clips])
        tokens, tmask = fit_text(np.asarray(tokens, np.float32), np.asarray(tmask, bool),
                                  cfg.text_length)
        skeleton = build_skeleton_batch([c[3] for c in clips], [c[4] for c in clips], jb,
                                        max_hops=cfg.max_hops, max_depth=cfg.max_depth)
        return Batch(skeleton=skeleton,
                     motion=MotionBatch(x1=x1, frame_mask=frame_mask, text_tokens=tokens,
                                        text_mask=tmask))

    # ---------------------------------------------------------------- iteration and resume
    def _make_iter(self):
        import grain  # lazy: grain imports JAX; configs import this module (train.config) without

        ds = self.sampler.dataset(self._step).map(lambda item: self.batch_at(item[0]))
        threads = int(self.config.get("prefetch", 0))
        options = grain.ReadOptions(num_threads=threads, prefetch_buffer_size=threads)
        return iter(ds.to_iter_dataset(options))

    def __iter__(self):
        return self

    def __next__(self):
        if self._iter is None:
            self._iter = self._make_iter()
        batch = next(self._iter)
        self._step += 1
        return batch

    @property
    def step(self) -> int:
        """The step of the next batch `next()` returns."""
        return self._step

    def state(self) -> dict:
        """A few ints that `restore` (or `make_loader(start_step=...)`) resumes from exactly."""
        return {"step": self._step, "seed": self.seed,
                "process_index": self.sampler.process_index,
                "process_count": self.sampler.process_count}

    def restore(self, state: dict) -> None:
        if int(state["seed"]) != self.seed:
            raise LoaderError(f"loader state has seed {state['seed']}, this loader {self.seed}")
        self._step = int(state["step"])
        self._iter = None


def make_loader(dataset, config, *, seed: int, process_index: int = 0, process_count: int = 1,
                text_cache=None, start_step: int = 0) -> Loader:
    """The training batch iterator (see the module docstring).

    Args:
      dataset: random-access clips (`data.shards.ShardedDataset` or any sequence of ClipRecords)
        with `.stats` (FeatureStats) and per-clip skeleton types (`.skeleton_types` with one entry
        per clip, or `record.skeleton_type`).
      config: `default_config()`-shaped ConfigDict.
      seed: stream seed.
      process_index, process_count: this process's slice of each global batch.
      text_cache: text interface (see module docstring); None uses `HashingTextEncoder`.
      start_step: the step of the first batch (exact resume).
    """
    return Loader(dataset, config, seed=seed, process_index=process_index,
                  process_count=process_count, text_cache=text_cache, start_step=start_step)
