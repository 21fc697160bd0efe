"""Conditional flow matching: the linear path and the three losses (paper Sec. 3.3, App. B.4).

  x_tau = (1 - tau) x0 + tau x1,   v* = x1 - x0,   tau ~ U(0, 1),   x0 ~ N(0, I)
  L = L_mse + lambda_geo L_geo + lambda_smooth L_smooth, where L_geo and L_smooth act on the
  one-step estimate x1_hat = x_tau + (1 - tau) v_theta.
Feature layout per joint: [position 0:3, rot6d 3:9, velocity 9:12].
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from unimate_jax.rotations import rot6d_to_matrix

POS, ROT, VEL = slice(0, 3), slice(3, 9), slice(9, 12)


class NormStats(NamedTuple):
    """Dataset-level feature statistics, (12,) each: root and non-root mean/std.

    Same field names as `unimate_jax.motion.FeatureStats`; `as_norm_stats` converts one.
    """

    root_mean: jax.Array
    root_std: jax.Array
    joint_mean: jax.Array
    joint_std: jax.Array


def as_norm_stats(stats) -> NormStats | None:
    """NormStats (float32 jnp) from anything with root/joint mean/std attributes, or None."""
    if stats is None:
        return None
    return NormStats(*(jnp.asarray(getattr(stats, f), jnp.float32) for f in NormStats._fields))


def interpolate(x0, x1, tau):
    """x_tau on the linear path; tau (B,) broadcasts over the remaining axes."""
    t = tau.reshape(tau.shape + (1,) * (x1.ndim - 1))
    return (1.0 - t) * x0 + t * x1


def target_velocity(x0, x1):
    return x1 - x0


def denoise(x_tau, v, tau):
    """One-step clean estimate x1_hat = x_tau + (1 - tau) v."""
    t = tau.reshape(tau.shape + (1,) * (x_tau.ndim - 1))
    return x_tau + (1.0 - t) * v


def denormalize(x, root_mask, stats: NormStats | None):
    """x * std + mean with root / non-root statistics; identity when stats is None."""
    if stats is None:
        return x
    r = root_mask[:, None, :, None]
    mean = jnp.where(r, stats.root_mean, stats.joint_mean)
    std = jnp.where(r, stats.root_std, stats.joint_std)
    return x * std + mean


def masked_mse(v, target, valid):
    """Sum over valid (B, T, J) entries of ||v - v*||^2 / (count * 12)."""
    w = valid.astype(jnp.float32)
    err = jnp.sum((v - target) ** 2, axis=-1)
    return jnp.sum(err * w) / jnp.maximum(jnp.sum(w) * v.shape[-1], 1.0)


def geodesic_distance(r6_a, r6_b, eps: float = 1e-6):
    """(...) arccos((tr(Ra^T Rb) - 1) / 2), argument clamped to [-1 + eps, 1 - eps]."""
    ra, rb = rot6d_to_matrix(r6_a), rot6d_to_matrix(r6_b)
    cos = (jnp.sum(ra * rb, axis=(-2, -1)) - 1.0) / 2.0
    return jnp.arccos(jnp.clip(cos, -1.0 + eps, 1.0 - eps))


def geodesic_loss(x1_hat, x1, valid, eps: float = 1e-6):
    """Mean geodesic angle between the (de-normalised) 6-D rotations over valid joints x frames."""
    w = valid.astype(jnp.float32)
    d = geodesic_distance(x1_hat[..., ROT], x1[..., ROT], eps)
    return jnp.sum(d * w) / jnp.maximum(jnp.sum(w), 1.0)


def smoothness_loss(x1_hat, valid):
    """Squared finite difference of the velocity channels over consecutive valid frames, / 3."""
    vel = x1_hat[..., VEL]
    w = (valid[:, 1:] & valid[:, :-1]).astype(jnp.float32)
    diff = jnp.sum((vel[:, 1:] - vel[:, :-1]) ** 2, axis=-1)
    return jnp.sum(diff * w) / jnp.maximum(3.0 * jnp.sum(w), 1.0)


def loss_fn(params, apply_fn, batch, rng, config, stats: NormStats | None = None):
    """The training objective on one batch.

    Args:
      params: model params; apply_fn: `TADiT.apply`.
      batch: `unimate_jax.model.batch.Batch` (skeleton + motion).
      rng: key for tau, x0 and the CFG text dropout.
      config: full config (uses config.flow).
      stats: NormStats (or motion.FeatureStats) to de-normalise the 6-D channels before the geodesic term.
    Returns:
      (loss, {"mse", "geo", "smooth", "total"}).
    """
    fc = config.flow
    stats = as_norm_stats(stats)
    skel, motion = batch.skeleton, batch.motion
    x1 = motion.x1.astype(jnp.float32)
    b = x1.shape[0]
    k_tau, k_x0, k_drop = jax.random.split(rng, 3)
    tau = jax.random.uniform(k_tau, (b,), jnp.float32)
    x0 = jax.random.normal(k_x0, x1.shape, jnp.float32)
    drop_text = jax.random.uniform(k_drop, (b,)) < fc.p_uncond
    x_tau = interpolate(x0, x1, tau)
    v = apply_fn({"params": params}, x_tau, tau, skel, motion.text_tokens, motion.text_mask,
                 motion.frame_mask, drop_text)
    valid = motion.frame_mask.astype(bool)[:, :, None] & skel.joint_mask.astype(bool)[:, None, :]
    mse = masked_mse(v, target_velocity(x0, x1), valid)
    x1_hat = denoise(x_tau, v, tau)
    root = skel.root_mask.astype(bool)
    geo = geodesic_loss(denormalize(x1_hat, root, stats), denormalize(x1, root, stats), valid,
                        fc.geodesic_eps)
    smooth = smoothness_loss(x1_hat, valid)
    total = mse + fc.lambda_geo * geo + fc.lambda_smooth * smooth
    return total, {"mse": mse, "geo": geo, "smooth": smooth, "total": total}
