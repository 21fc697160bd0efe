"""Fréchet distance between feature sets (FID over kinetic features), and its per-skeleton mean.

FID(A, B) = |mu_A - mu_B|^2 + tr(S_A + S_B - 2 (S_A S_B)^(1/2)) with sample means and unbiased
covariances of the two sets. Kinetic features have 3 J entries, so a Fréchet distance exists
only between clips of one skeleton (one joint count and joint order): `per_skeleton_fid` computes
it per skeleton and reports the unweighted mean over skeletons, so a skeleton with many prompts
does not outweigh one with few.

Features are z-scored with the reference set's per-dimension mean and std before the distance
(Bailando's FID_k protocol): raw kinetic features span orders of magnitude between a foot and the
pelvis, and without it the largest ones decide the score alone. The reference std of a dimension
is floored at STD_FLOOR times the median over dimensions: with a few references per skeleton, a
joint that barely moves in all of them (a snake's head while it stands still) has a std of
rounding size, and dividing by it made one dimension worth 1e13 (a drift of 1 mm read as 1e6
sigmas). The floor caps any dimension's weight at 1 / STD_FLOOR^2 = 100 typical dimensions and
changes nothing above it. A reference that is constant in every dimension is left unscaled.
"""
from __future__ import annotations

import dataclasses
import warnings
from typing import Mapping

import numpy as np
import scipy.linalg

from unimate_jax.errors import UnimateError


STD_FLOOR = 0.1  # fraction of the median reference std below which a dimension's std is raised


class FidError(UnimateError, ValueError):
    """Bad FID input: shapes that disagree, fewer than two samples, NaN."""


def _as_set(feats, what: str) -> np.ndarray:
    x = np.asarray(feats, dtype=np.float64)
    if x.ndim != 2:
        raise FidError(f"{what} features must be (N, F), got shape {x.shape}")
    if x.shape[0] < 2:
        raise FidError(f"{what} set has {x.shape[0]} sample(s); a covariance needs at least 2")
    if not np.isfinite(x).all():
        raise FidError(f"{what} features contain NaN or inf values")
    return x


def frechet_distance_from_stats(mu_a, sigma_a, mu_b, sigma_b, eps: float = 1e-6) -> float:
    """Fréchet distance between N(mu_a, sigma_a) and N(mu_b, sigma_b).

    Args:
      mu_a, mu_b: (F,) means.
      sigma_a, sigma_b: (F, F) symmetric PSD covariances.
      eps: diagonal offset tried when sqrtm of the product is singular or non-finite.
    Returns:
      the distance (>= 0; rounding below zero is clamped).
    """
    mu_a, mu_b = np.atleast_1d(np.asarray(mu_a, np.float64)), np.atleast_1d(np.asarray(mu_b, np.float64))
    sigma_a = np.atleast_2d(np.asarray(sigma_a, np.float64))
    sigma_b = np.atleast_2d(np.asarray(sigma_b, np.float64))
    f = mu_a.shape[0]
    if mu_b.shape != (f,) or sigma_a.shape != (f, f) or sigma_b.shape != (f, f):
        raise FidError(f"statistics disagree: means {mu_a.shape} / {mu_b.shape}, "
                       f"covariances {sigma_a.shape} / {sigma_b.shape}")
    diff = mu_a - mu_b
    with warnings.catch_warnings():  # singular products are expected with few samples
        warnings.simplefilter("ignore")
        covmean = scipy.linalg.sqrtm(sigma_a @ sigma_b)
        if not np.isfinite(covmean).all():
            offset = np.eye(f) * eps
            covmean = scipy.linalg.sqrtm((sigma_a + offset) @ (sigma_b + offset))
    scale = max(float(np.trace(sigma_a) + np.trace(sigma_b)), 1e-300)
    if np.iscomplexobj(covmean):
        if np.isfinite(covmean).all() and np.abs(np.diagonal(covmean).imag).max() <= 1e-3 * scale:
            covmean = covmean.real  # rounding noise of a (near-)singular product
        else:
            covmean = None
    if covmean is None or not np.isfinite(covmean).all():
        # sqrtm failed: tr (S_a S_b)^(1/2) = sum sqrt(eig(S_a^(1/2) S_b S_a^(1/2))), a symmetric PSD
        # matrix whose eigenvalues are real; clip the negative rounding noise.
        w, v = np.linalg.eigh((sigma_a + sigma_a.T) / 2)
        root = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
        inner = np.linalg.eigvalsh(root @ sigma_b @ root)
        tr_covmean = float(np.sqrt(np.clip(inner, 0, None)).sum())
    else:
        tr_covmean = float(np.trace(covmean))
    d = float(diff @ diff + np.trace(sigma_a) + np.trace(sigma_b) - 2.0 * tr_covmean)
    return max(d, 0.0)


def frechet_distance(feats_a, feats_b, eps: float = 1e-6) -> float:
    """Fréchet distance between two feature sets (N_a, F) and (N_b, F), N >= 2 each.

    Means and unbiased (N - 1) covariances, as in pytorch-fid and Bailando; no normalisation.
    """
    a, b = _as_set(feats_a, "first"), _as_set(feats_b, "second")
    if a.shape[1] != b.shape[1]:
        raise FidError(f"feature sizes differ: {a.shape[1]} vs {b.shape[1]} (different skeletons "
                       f"have different joint counts; use per_skeleton_fid)")
    return frechet_distance_from_stats(a.mean(0), np.cov(a, rowvar=False).reshape(a.shape[1], -1),
                                       b.mean(0), np.cov(b, rowvar=False).reshape(b.shape[1], -1), eps)


def normalize_features(generated, reference) -> tuple[np.ndarray, np.ndarray]:
    """Both sets z-scored with the reference's per-dimension mean and std (module docstring)."""
    gen, ref = _as_set(generated, "generated"), _as_set(reference, "reference")
    if gen.shape[1] != ref.shape[1]:
        raise FidError(f"feature sizes differ: generated {gen.shape[1]}, reference {ref.shape[1]}")
    mean, std = ref.mean(0), ref.std(0)
    floor = STD_FLOOR * float(np.median(std))
    std = np.maximum(std, floor) if floor > 0 else np.where(std > 0, std, 1.0)
    return (gen - mean) / std, (ref - mean) / std


def fid(generated, reference, *, normalize: bool = True) -> float:
    """FID of one skeleton's generated kinetic features (N, 3J) against its reference (M, 3J)."""
    if normalize:
        generated, reference = normalize_features(generated, reference)
    return frechet_distance(generated, reference)


@dataclasses.dataclass(frozen=True)
class FidReport:
    """FID per skeleton and their unweighted mean."""

    mean: float
    per_skeleton: dict

    def as_dict(self) -> dict:
        return {"mean": self.mean, "per_skeleton": dict(self.per_skeleton)}


def per_skeleton_fid(generated: Mapping, reference: Mapping, *, normalize: bool = True) -> FidReport:
    """FID per skeleton, averaged over skeletons.

    Args:
      generated: skeleton key -> (N, 3 J) kinetic features of the clips generated for it.
      reference: skeleton key -> (M, 3 J) kinetic features of its ground-truth clips; the same
        keys as `generated`.
      normalize: z-score with the reference statistics first (module docstring).
    Returns:
      FidReport(mean over skeletons, {key: fid}).
    """
    if set(generated) != set(reference):
        missing = sorted(map(str, set(generated) ^ set(reference)))
        raise FidError(f"generated and reference sets name different skeletons: {', '.join(missing)}")
    if not generated:
        raise FidError("no skeletons to evaluate")
    per = {}
    for key in generated:
        try:
            per[key] = fid(generated[key], reference[key], normalize=normalize)
        except FidError as e:
            raise FidError(f"skeleton {key!r}: {e}") from None
    return FidReport(float(np.mean(list(per.values()))), per)
