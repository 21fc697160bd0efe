"""Conditional flow matching: the linear path and the three losses (paper Sec. 3.3, App. B.4).

  x_tau = (1 - tau) x0 + tau x1,   v* = x1 - x0,   tau ~ U(0, 1),   x0 ~ N(0, I)
  L = L_mse + lambda_geo L_geo + lambda_smooth L_smooth, where L_geo and L_smooth act on the
  one-step estimate x1_hat = x_tau + (1 - tau) v_theta.
Each term is a mean over a sample's valid entries, then over samples (the paper's per-sample
averaging, `flow.loss_average="sample"`), so long, many-joint clips do not outweigh the others;
"token" divides by the whole batch's valid count instead.
Feature layout per joint: [position 0:3, rot6d 3:9, velocity 9:12].
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from unimate_jax.rotations import geodesic_angle, rot6d_to_matrix

POS, ROT, VEL = slice(0, 3), slice(3, 9), slice(9, 12)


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


def masked_mean(values, weights, average: str = "sample"):
    """Weighted mean of (B, ...) `values`: per sample then over the samples that have weight
    ("sample"), or over every weighted entry of the batch at once ("token")."""
    b = values.shape[0]
    num = jnp.sum((values * weights).reshape(b, -1), axis=1)
    den = jnp.sum(jnp.broadcast_to(weights, values.shape).reshape(b, -1), axis=1)
    if average == "token":
        return jnp.sum(num) / jnp.maximum(jnp.sum(den), 1.0)
    if average != "sample":
        raise ValueError(f"flow.loss_average {average!r}; expected 'sample' or 'token'")
    has = den > 0
    per_sample = jnp.where(has, num / jnp.maximum(den, 1.0), 0.0)
    return jnp.sum(per_sample) / jnp.maximum(jnp.sum(has), 1)


def masked_mse(v, target, valid, average: str = "sample"):
    """Mean over valid (B, T, J) entries of ||v - v*||^2 / 12."""
    err = jnp.mean((v - target) ** 2, axis=-1)
    return masked_mean(err, valid.astype(jnp.float32), average)


def geodesic_loss(x1_hat, x1, valid, eps: float = 1e-6, average: str = "sample"):
    """Mean geodesic angle between the (de-normalised) 6-D rotations over valid joints x frames."""
    d = geodesic_angle(rot6d_to_matrix(x1_hat[..., ROT]), rot6d_to_matrix(x1[..., ROT]), eps)
    return masked_mean(d, valid.astype(jnp.float32), average)


def smoothness_loss(x1_hat, valid, average: str = "sample"):
    """Squared finite difference of the velocity channels over consecutive valid frames, / 3."""
    vel = x1_hat[..., VEL]
    w = (valid[:, 1:] & valid[:, :-1]).astype(jnp.float32)
    diff = jnp.mean((vel[:, 1:] - vel[:, :-1]) ** 2, axis=-1)
    return masked_mean(diff, w, average)


def loss_fn(params, apply_fn, batch, rng, config, stats=None):
    """The training objective on one batch.

    Args:
      params: model params; apply_fn: `TADiT.apply`.
      batch: `unimate_jax.data.batch.Batch` (skeleton + motion).
      rng: key for tau, x0 and the CFG text dropout.
      config: full config (uses config.flow).
      stats: `motion.FeatureStats` to de-normalise the 6-D channels before the geodesic term
        (joint 0 is the root, as in every BFS-ordered batch).
    Returns:
      (loss, {"mse", "geo", "smooth", "total"}).
    """
    fc = config.flow
    average = str(fc.get("loss_average", "sample"))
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
    mse = masked_mse(v, target_velocity(x0, x1), valid, average)
    x1_hat = denoise(x_tau, v, tau)
    de = (lambda x: x) if stats is None else stats.denormalize
    geo = geodesic_loss(de(x1_hat), de(x1), valid, fc.geodesic_eps, average)
    smooth = smoothness_loss(x1_hat, valid, average)
    total = mse + fc.lambda_geo * geo + fc.lambda_smooth * smooth
    return total, {"mse": mse, "geo": geo, "smooth": smooth, "total": total}
