"""Text consistency: does a clip do what its prompt says? A small action classifier as the judge.

The judge is a classifier over `ACTIONS`, the action vocabulary of the procedural zoo's scripted,
captioned motions (`data.zoo.MOTIONS`), trained on those motions. It is topology-agnostic: its
input is a fixed-length vector computed from world joint positions alone (`clip_features`), with
every per-joint quantity pooled over joints, so it reads a snake, a spider and a robot arm alike
and never looks at joint names or counts. Its score for a set of generated clips is the top-k
accuracy of its prediction against the action of each clip's prompt, and the R-precision among
the actions an evaluation asked for (`score_prompts`).

Prompts -> actions (`prompt_action`): ordered keyword rules over the zoo caption vocabulary (and
the synonyms users and the paper's Truebones prompts write), first match wins:

    gets up / stands up / rises from       -> none (the reverse of lying down)
    picks up, grabs, places, sets down     -> pick_and_place
    flaps / beats its wings                -> flap_wings
    wags, swings its tail                  -> wag_tail
    slithers, wavy line, body waving       -> slither
    waves                                  -> wave
    turns / rotates / swivels / swims ... left, counterclockwise   -> turn_left
    turns / rotates / swivels / swims ... right, clockwise         -> turn_right
    pounces, jumps, leaps, hops, springs   -> jump
    strikes, lunges, attacks, charges, snaps / bites forward     -> strike_forward
    lies, lie down, gets down, lowers itself to the ground        -> lie_down
    swims, through the water               -> swim
    runs, sprints, gallops, jogs           -> run
    walks, steps, trots, strolls           -> walk
    stands still, idle, still, rests in place, without moving    -> stand_still

The zoo's `rotate_base` (robot arms, lamps) is a yaw in place and its captions say "rotates its
base to the left" / "swivels to the right", so it is folded into `turn_left` / `turn_right`.
A prompt that matches no rule ("A crab eats.", "A parrot preens its feathers.") has no action:
such clips are left out of the accuracy and counted as `unmapped` in the report.

Inputs are canonical positions: y up, unit topology diameter, 30 FPS, the first frame facing +z
(`motion.canonicalize`; `animation_features` does it). Everything is numpy/scipy: training the
bundled judge (`unimate train-judge --out FILE`) takes seconds on a CPU.
"""
from __future__ import annotations

import dataclasses
import io
import json
import re
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import scipy.optimize

from unimate_jax import kinematics, motion, names
from unimate_jax.animation import Animation
from unimate_jax.data import zoo
from unimate_jax.errors import UnimateError
from unimate_jax.fileio import atomic_write_bytes

ACTIONS = ("walk", "run", "turn_left", "turn_right", "jump", "stand_still", "lie_down", "wave",
           "wag_tail", "flap_wings", "slither", "swim", "strike_forward", "pick_and_place")
FPS = 30.0
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "assets" / "text_consistency.npz"
FORMAT = 1
# Zoo seeds of the judge: training zoo rigs use seed 0 and the held-out evaluation rigs 5000
# (`eval.configs.zoo_heldout`), so the judge's own training and test clips come from seeds of their own.
TRAIN_SEED, TEST_SEED = 7001, 7002


class TextConsistencyError(UnimateError, ValueError):
    """Bad text-consistency input (shapes, NaN, an unreadable model file)."""


# ============================================================================ prompts -> actions
_W = r"[^.;]*?"  # within one clause
_RULES: tuple[tuple[str | None, str], ...] = (
    (None, r"\b(gets?|getting|stands?|standing) up\b|\brises? from\b"),
    ("pick_and_place", r"\bpicks? up\b|\bgrabs?\b|\bplaces? (it|them|the|an?)\b|\bsets? (it |them )?down\b"
     r"|\bobjects?\b"),
    ("flap_wings", r"\b(flaps?|flapping|beats?|beating)\b" + _W + r"\bwings?\b|\bflaps?\b|\bflapping\b"),
    ("wag_tail", r"\bwags?\b|\bwagging\b|\bswings? its tail\b"),
    ("slither", r"\bslither(s|ing)?\b|\bwavy line\b|\bbody waving\b"),
    ("wave", r"\bwaves?\b|\bwaving\b"),
    ("turn_left", r"\b(turns?|turning|rotates?|rotating|swivels?|swivell?ing|swims?|veers?)\b" + _W
     + r"\bleft\b|\b(counter ?clockwise|anti ?clockwise)\b"),  # hyphens are read as spaces
    ("turn_right", r"\b(turns?|turning|rotates?|rotating|swivels?|swivell?ing|swims?|veers?)\b" + _W
     + r"\bright\b|\bclockwise\b"),
    ("jump", r"\bpounc(e|es|ing)\b|\bjump(s|ing)?\b|\bleap(s|ing)?\b|\bhops?\b|\bhopping\b|\bsprings?\b"),
    ("strike_forward", r"\bstrik(e|es|ing)\b|\blung(e|es|ing)\b|\battack(s|ing)?\b|\bcharg(e|es|ing)\b"
     r"|\b(snaps?|bites?)\b" + _W + r"\bforward\b"),
    ("lie_down", r"\blies\b|\blie down\b|\blying\b|\bgets? down\b|\blowers itself to the ground\b"),
    ("swim", r"\bswims?\b|\bis swimming\b|\bthrough the water\b"),
    ("run", r"\bruns?\b|\brunning\b|\bsprints?\b|\bsprinting\b|\bgallops?\b|\bjogs?\b"),
    ("walk", r"\bwalks?\b|\bwalking\b|\bsteps?\b|\btrots?\b|\bstrolls?\b"),
    ("stand_still", r"\bstill\b|\bidle\b|\bwithout moving\b|\brests? in place\b|\bstands? in place\b"),
)
_COMPILED = tuple((a, re.compile(p)) for a, p in _RULES)


def prompt_action(prompt: str) -> str | None:
    """The action of a prompt (module docstring), or None when no rule matches."""
    text = " ".join(str(prompt).lower().replace("-", " ").split())
    for action, pattern in _COMPILED:
        if pattern.search(text):
            return action
    return None


def zoo_action(motion: str, captions: Sequence[str]) -> str:
    """The action label of a zoo clip: its motion, `rotate_base` folded into a turn."""
    if motion == "rotate_base":
        return prompt_action(captions[0])
    return motion


# ============================================================================ features
FEATURE_NAMES = (
    "fwd_speed", "lat_speed", "abs_lat_speed", "path_speed", "root_fwd_speed",
    "rise", "drop", "net_height", "mid_bump", "height_vel_std",
    "yaw", "abs_yaw", "yaw_oscillation", "yaw_rate_std",
    "log_extent_end", "log_extent_min", "log_hextent_end",
    "log_speed_mean", "log_speed_max", "log_speed_median", "speed_spread", "log_amp_mean", "log_amp_max",
    "vertical_share", "moving_forward", "moving_height", "moving_lateral", "moving_asymmetry",
    "moving_fraction", "peak_freq", "mean_freq", "log_pose_end", "log_pose_peak", "pose_return",
)


def _yaw_between(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation about +y (counter-clockwise seen from above) that best maps points a onto b (xz)."""
    cross = np.sum(a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2])
    dot = np.sum(a[:, 0] * b[:, 0] + a[:, 2] * b[:, 2])
    return float(np.arctan2(cross, dot))


def _rot_y(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def clip_features(positions, fps: float = FPS) -> np.ndarray:
    """(len(FEATURE_NAMES),) topology-agnostic motion features of a clip.

    Args:
      positions: (T, J, 3) canonical world positions (y up, unit diameter, first frame facing +z),
        T >= 4, J >= 2.
      fps: frame rate (rates are per second).
    """
    p = np.asarray(positions, np.float64)
    if p.ndim != 3 or p.shape[-1] != 3:
        raise TextConsistencyError(f"positions must be (T, J, 3), got shape {p.shape}")
    t, j = p.shape[:2]
    if t < 4 or j < 2:
        raise TextConsistencyError(f"text consistency needs at least 4 frames and 2 joints, got {p.shape}")
    if not np.isfinite(p).all():
        raise TextConsistencyError("positions contain NaN or inf values")
    dur = (t - 1) / float(fps)
    c = p.mean(axis=1)  # (T, 3) centroid
    r = p[:, 0]
    step = np.diff(c, axis=0)
    fwd, lat = (c[-1, 2] - c[0, 2]) / dur, (c[-1, 0] - c[0, 0]) / dur
    path = np.linalg.norm(step[:, [0, 2]], axis=-1).sum() / dur
    y = c[:, 1] - c[0, 1]
    k = max(1, int(round(0.15 * t)))
    mid = y[t // 4: t - t // 4].mean() - 0.5 * (y[:k].mean() + y[-k:].mean())
    # Yaw: frame-to-frame best rotation of the centred horizontal layout, accumulated.
    rel = p - c[:, None]
    dpsi = np.array([_yaw_between(rel[i], rel[i + 1]) for i in range(t - 1)])
    psi = np.concatenate([[0.0], np.cumsum(dpsi)])
    yaw = psi[-1]
    # Body frame: centred and un-yawed (so a turn is not articulation).
    local = np.einsum("tab,tjb->tja", _rot_y(-psi), rel)
    ext = p[..., 1].max(1) - p[..., 1].min(1)
    hext = np.linalg.norm(local[..., [0, 2]], axis=-1).max(1)
    eps = 1e-4
    vel = np.diff(local, axis=0) * fps  # (T-1, J, 3)
    speed = np.linalg.norm(vel, axis=-1).mean(0)  # (J,)
    amp = np.sqrt(local.var(axis=0).sum(-1))  # (J,)
    energy = np.sum(vel ** 2)
    vertical = float(np.sum(vel[..., 1] ** 2) / energy) if energy > 1e-12 else 0.0
    w = amp ** 2
    w = w / w.sum() if w.sum() > 1e-12 else np.full(j, 1.0 / j)
    rest = local[0]
    fwd_w = float(w @ rest[:, 2] - rest[:, 2].mean())
    height_w = float(w @ rest[:, 1] - rest[:, 1].mean())
    lat_w = float(w @ np.abs(rest[:, 0]) - np.abs(rest[:, 0]).mean())
    asym = float(abs(w @ rest[:, 0]))
    moving = float(np.mean(amp > 0.25 * amp.max())) if amp.max() > 1e-9 else 0.0
    # Spectrum of the body-frame motion (all joints and axes), DC removed, Hann window.
    sig = (local - local.mean(0)) * np.hanning(t)[:, None, None]
    power = (np.abs(np.fft.rfft(sig, axis=0)) ** 2).sum(axis=(1, 2))
    freqs = np.fft.rfftfreq(t, 1.0 / fps)
    power[0] = 0.0
    if power.sum() > 1e-12:
        peak, mean_f = float(freqs[int(power.argmax())]), float(freqs @ power / power.sum())
    else:
        peak = mean_f = 0.0
    dev = np.linalg.norm(local - local[:1], axis=-1).mean(1)  # (T,) mean pose change
    out = np.array([
        fwd, lat, abs(lat), path, (r[-1, 2] - r[0, 2]) / dur,
        y.max(), -y.min(), y[-1], mid, np.std(np.diff(c[:, 1]) * fps),
        yaw, abs(yaw), np.abs(dpsi).sum() - abs(yaw), np.std(dpsi * fps),
        np.log((ext[-1] + eps) / (ext[0] + eps)), np.log((ext.min() + eps) / (ext[0] + eps)),
        np.log((hext[-1] + eps) / (hext[0] + eps)),
        np.log(eps + speed.mean()), np.log(eps + speed.max()), np.log(eps + np.median(speed)),
        speed.std() / (speed.mean() + eps), np.log(eps + amp.mean()), np.log(eps + amp.max()),
        vertical, fwd_w, height_w, lat_w, asym, moving, peak, mean_f,
        np.log(eps + dev[-1]), np.log(eps + dev.max()), dev[-1] / (dev.max() + eps),
    ])
    assert out.shape == (len(FEATURE_NAMES),)
    return out


def canonical_positions(animation, facing=None) -> np.ndarray:
    """(T, J, 3) world positions of `animation` canonicalised (`motion.canonicalize`, 30 FPS)."""
    can = motion.canonicalize(animation, facing, fps=FPS)
    return kinematics.world_positions(can.animation)


def animation_features(animation, facing=None) -> np.ndarray:
    """`clip_features` of an `Animation` in any frame (canonicalised first; facing from names)."""
    return clip_features(canonical_positions(animation, facing), FPS)


# ============================================================================ the zoo data
@dataclasses.dataclass(frozen=True)
class Dataset:
    """Feature rows of scripted zoo clips with their action labels (indices into `actions`)."""

    features: np.ndarray
    labels: np.ndarray
    families: tuple
    actions: tuple = ACTIONS


def zoo_dataset(seed: int = TRAIN_SEED, families: Sequence[str] | None = None, clips_per_motion: int = 24,
                frames: Sequence[int] = (40, 60, 90), clip_frames: int = 90, jitter: float = 0.01,
                styles=None) -> Dataset:
    """Scripted zoo clips -> features and labels.

    Every (family, motion) pair gets `clips_per_motion` clips, each on a fresh skeleton of the
    family (proportions, chain lengths drawn from `seed`); a random window of a length drawn
    from `frames` is cut from each `clip_frames`-frame clip and re-canonicalised, as the trainer
    crops its windows. Half of the windows get white noise on every joint (standard deviation
    drawn from [0, `jitter`] diameters) and, independently, half get white noise on the whole
    body (the same offset for every joint, from [0, 3 `jitter`]: root jitter), so the judge does
    not read jitter, which generated clips have and scripted ones lack, as another action. Joint
    names play no part (the features read positions only).
    """
    feats, labels, fams = [], [], []
    for family in families or zoo.FAMILIES:
        fi = zoo.FAMILIES.index(family)
        for mi, m in enumerate(zoo.FAMILY_MOTIONS[family]):
            for k in range(clips_per_motion):
                rng = np.random.default_rng([int(seed), fi, mi, k])
                rig = zoo.make_rig(family, rng, styles)
                clip = zoo.make_clip(rig, m, rng, clip_frames)
                n = int(frames[int(rng.integers(len(frames)))])
                start = int(rng.integers(0, max(clip_frames - n, 0) + 1))
                a = clip.animation
                window = Animation(a.skeleton, a.rotations[start:start + n], a.root_positions[start:start + n],
                                   a.fps, None, a.name)
                std = names.standardize(a.skeleton.names)
                pair = names.facing_pair(std, a.skeleton.names)
                pos = canonical_positions(window, pair)
                if jitter > 0 and rng.random() < 0.5:  # per joint
                    pos = pos + rng.normal(size=pos.shape) * rng.uniform(0.0, jitter)
                if jitter > 0 and rng.random() < 0.5:  # the whole body (root jitter)
                    pos = pos + rng.normal(size=(n, 1, 3)) * rng.uniform(0.0, 3 * jitter)
                feats.append(clip_features(pos, FPS))
                labels.append(ACTIONS.index(zoo_action(m, clip.captions)))
                fams.append(family)
    return Dataset(np.stack(feats), np.asarray(labels, np.int64), tuple(fams))


# ============================================================================ the classifier
@dataclasses.dataclass(frozen=True, eq=False)
class ActionClassifier:
    """Standardised features -> (optional tanh hidden layer) -> softmax over `actions`."""

    actions: tuple
    mean: np.ndarray
    std: np.ndarray
    weights: tuple  # ((F, H), (H,), (H, C), (C,)) or ((F, C), (C,))
    meta: dict = dataclasses.field(default_factory=dict)

    def logits(self, features) -> np.ndarray:
        x = np.atleast_2d(np.asarray(features, np.float64))
        if x.shape[1] != len(self.mean):
            raise TextConsistencyError(f"features have {x.shape[1]} entries, the classifier reads {len(self.mean)}")
        return _forward(self.weights, (x - self.mean) / self.std)

    def probabilities(self, features) -> np.ndarray:
        z = self.logits(features)
        z = np.exp(z - z.max(1, keepdims=True))
        return z / z.sum(1, keepdims=True)

    def predict(self, features) -> list[str]:
        return [self.actions[i] for i in self.logits(features).argmax(1)]

    def save(self, path) -> None:
        """Writes the classifier as one small .npz (weights, standardisation, actions, meta)."""
        buf = io.BytesIO()
        arrays = {f"w{i}": w for i, w in enumerate(self.weights)}
        meta = dict(self.meta, format=FORMAT, actions=list(self.actions), feature_names=list(FEATURE_NAMES))
        np.savez(buf, mean=self.mean, std=self.std, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
                 **arrays)
        atomic_write_bytes(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path=None) -> "ActionClassifier":
        """A classifier file (default: the bundled `assets/text_consistency.npz`)."""
        path = Path(path) if path is not None else DEFAULT_MODEL
        if not path.is_file():
            raise TextConsistencyError(f"text-consistency model not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["meta"]).decode())
                weights = tuple(z[f"w{i}"] for i in range(sum(k.startswith("w") for k in z.files)))
                mean, std = z["mean"], z["std"]
        except (OSError, ValueError, KeyError, UnicodeDecodeError) as e:
            raise TextConsistencyError(f"{path} is not a text-consistency model ({type(e).__name__}: {e})") from None
        if meta.get("format") != FORMAT or tuple(meta.get("feature_names", ())) != FEATURE_NAMES:
            raise TextConsistencyError(f"{path}: written for other features (format {meta.get('format')}); "
                                       "retrain it with `unimate train-judge`")
        return cls(tuple(meta["actions"]), mean, std, weights, meta)


def _forward(weights, x):
    if len(weights) == 2:
        return x @ weights[0] + weights[1]
    return np.tanh(x @ weights[0] + weights[1]) @ weights[2] + weights[3]


def fit(features, labels, *, actions: Sequence[str] = ACTIONS, hidden: int = 0, l2: float = 1e-3,
        seed: int = 0, max_iter: int = 500) -> ActionClassifier:
    """Fits the classifier by L-BFGS on the class-balanced softmax cross-entropy + l2 penalty.

    Args:
      features: (N, F) `clip_features` rows; labels: (N,) indices into `actions`.
      hidden: width of a tanh hidden layer (0: multinomial logistic regression).
      l2: weight penalty (on the standardised features).
    """
    x = np.asarray(features, np.float64)
    y = np.asarray(labels, np.int64)
    n_cls = len(actions)
    mean, std = x.mean(0), x.std(0)
    std = np.where(std > 1e-9, std, 1.0)
    xs = (x - mean) / std
    counts = np.bincount(y, minlength=n_cls).astype(np.float64)
    sample_w = (1.0 / np.maximum(counts, 1.0))[y]
    sample_w /= sample_w.sum()
    onehot = np.eye(n_cls)[y]
    f = x.shape[1]
    rng = np.random.default_rng(seed)
    if hidden:
        shapes = [(f, hidden), (hidden,), (hidden, n_cls), (n_cls,)]
        init = [rng.normal(size=shapes[0]) / np.sqrt(f), np.zeros(hidden),
                rng.normal(size=shapes[2]) / np.sqrt(hidden), np.zeros(n_cls)]
    else:
        shapes = [(f, n_cls), (n_cls,)]
        init = [np.zeros(shapes[0]), np.zeros(n_cls)]
    sizes = [int(np.prod(s)) for s in shapes]

    def unpack(theta):
        out, k = [], 0
        for s, n in zip(shapes, sizes):
            out.append(theta[k:k + n].reshape(s))
            k += n
        return out

    def loss(theta):
        w = unpack(theta)
        if hidden:
            h = np.tanh(xs @ w[0] + w[1])
            z = h @ w[2] + w[3]
        else:
            z = xs @ w[0] + w[1]
        z = z - z.max(1, keepdims=True)
        logp = z - np.log(np.exp(z).sum(1, keepdims=True))
        value = -np.sum(sample_w * np.sum(onehot * logp, 1))
        g_z = (np.exp(logp) - onehot) * sample_w[:, None]
        mats = [0, 2] if hidden else [0]
        value += 0.5 * l2 * sum(np.sum(w[i] ** 2) for i in mats)
        if hidden:
            g2, g3 = h.T @ g_z, g_z.sum(0)
            g_h = (g_z @ w[2].T) * (1 - h ** 2)
            grads = [xs.T @ g_h + l2 * w[0], g_h.sum(0), g2 + l2 * w[2], g3]
        else:
            grads = [xs.T @ g_z + l2 * w[0], g_z.sum(0)]
        return value, np.concatenate([g.ravel() for g in grads])

    res = scipy.optimize.minimize(loss, np.concatenate([w.ravel() for w in init]), jac=True,
                                  method="L-BFGS-B", options={"maxiter": max_iter})
    weights = tuple(w.astype(np.float32) for w in unpack(res.x))
    return ActionClassifier(tuple(actions), mean, std, weights,
                            {"hidden": int(hidden), "l2": float(l2), "train_clips": int(len(y)),
                             "train_loss": float(res.fun)})


# ============================================================================ scores
def top_k_accuracy(probabilities, labels, k: int = 1) -> float:
    """Fraction of rows whose label is among the k most probable classes."""
    p = np.asarray(probabilities)
    y = np.asarray(labels)
    if len(y) == 0:
        return float("nan")
    rank = (p > p[np.arange(len(y)), y][:, None]).sum(1)  # classes strictly more probable
    return float(np.mean(rank < k))


def r_precision(probabilities, labels, candidates: Sequence[int], k: int = 1) -> float:
    """R-precision@k: the label ranked among the k best of `candidates` (class indices) only."""
    p = np.asarray(probabilities)[:, list(candidates)]
    pos = {c: i for i, c in enumerate(candidates)}
    return top_k_accuracy(p, [pos[int(y)] for y in labels], k)


def score_prompts(classifier: ActionClassifier, features, prompts: Sequence[str],
                     candidates: Sequence[str] | None = None) -> dict:
    """Scores of generated clips against their prompts.

    Args:
      classifier: the judge.
      features: (N, F) `clip_features` of the clips.
      prompts: (N,) the prompt of each clip.
      candidates: actions to rank among for R-precision (default: the actions of `prompts`).
    Returns:
      {"top1", "top3", "r_precision_1", "r_precision_3", "clips" (scored), "unmapped" (clips whose
      prompt has no action), "candidates"}; NaN scores when no prompt maps to an action.
    """
    actions = [prompt_action(p) for p in prompts]
    keep = [i for i, a in enumerate(actions) if a is not None and a in classifier.actions]
    out = {"clips": len(keep), "unmapped": len(actions) - len(keep)}
    cand = sorted({actions[i] for i in keep} if candidates is None else
                  {a for a in candidates if a in classifier.actions})
    out["candidates"] = cand
    if not keep:
        return dict(out, top1=float("nan"), top3=float("nan"), r_precision_1=float("nan"),
                    r_precision_3=float("nan"))
    probs = classifier.probabilities(np.asarray(features)[keep])
    labels = [classifier.actions.index(actions[i]) for i in keep]
    idx = [classifier.actions.index(a) for a in cand]
    return dict(out, top1=top_k_accuracy(probs, labels, 1), top3=top_k_accuracy(probs, labels, 3),
                r_precision_1=r_precision(probs, labels, idx, 1),
                r_precision_3=r_precision(probs, labels, idx, 3))


# ============================================================================ training command
def train_zoo_classifier(*, seed: int = TRAIN_SEED, test_seed: int = TEST_SEED, clips_per_motion: int = 24,
                         hidden: int = 0, held_out_families: Sequence[str] = ("spider",)) -> tuple:
    """Trains the bundled judge on every zoo family and measures it.

    Returns (classifier, report): the report holds top-1/top-3 accuracy on fresh skeletons
    (`test_seed`), the same with the labels of the training set shuffled (chance), and a
    leave-family-out score (trained without `held_out_families`, tested on them).
    """
    t0 = time.perf_counter()
    train = zoo_dataset(seed, clips_per_motion=clips_per_motion)
    test = zoo_dataset(test_seed, clips_per_motion=max(4, clips_per_motion // 3))
    model = fit(train.features, train.labels, hidden=hidden)
    p = model.probabilities(test.features)
    report = {"train_clips": int(len(train.labels)), "test_clips": int(len(test.labels)),
              "top1": top_k_accuracy(p, test.labels, 1), "top3": top_k_accuracy(p, test.labels, 3),
              "chance": float(np.max(np.bincount(test.labels)) / len(test.labels))}
    shuffled = fit(train.features, np.random.default_rng(seed).permutation(train.labels), hidden=hidden)
    report["shuffled_top1"] = top_k_accuracy(shuffled.probabilities(test.features), test.labels, 1)
    kept = [f for f in zoo.FAMILIES if f not in held_out_families]
    rows = np.isin(np.asarray(train.families), kept)
    lofo = fit(train.features[rows], train.labels[rows], hidden=hidden)
    trows = ~np.isin(np.asarray(test.families), kept)
    if trows.any():
        report["held_out_families"] = list(held_out_families)
        report["held_out_family_top1"] = top_k_accuracy(lofo.probabilities(test.features[trows]),
                                                        test.labels[trows], 1)
    report["seconds"] = time.perf_counter() - t0
    model = dataclasses.replace(model, meta=dict(model.meta, seed=seed, test_seed=test_seed, report=report))
    return model, report
