"""The jitted sampler: Euler integration of the flow in one `lax.scan`, with CFG and known values.

  x_{k+1} = x_k + (1/N) v_hat(x_k, k/N),   v_hat = v_u + s (v_c - v_u)
with the conditional and unconditional halves in ONE forward call of batch 2B. Known values
(keyframes, in-betweening, editing, expansion) are held on the linear path: before each step the
known entries of x become (1 - tau) x0 + tau x_known, and the output equals x_known there.
One compile per (batch, frames, joint bucket); cfg_scale is traced, num_steps is static.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from unimate_jax.data.batch import BatchError, validate_sampler_inputs


def make_sampler(model, config, compiler_options=None):
    """Returns `sample(params, rng, skel, text_tokens, text_mask, frame_mask, known_values=None,
    known_mask=None, cfg_scale=config.sampling.cfg_scale, num_steps=config.sampling.num_steps)`
    -> (B, T, J, 12) normalised features (zeros on padded joints and frames).

    `model` is anything with a Linen-style `apply({"params": p}, x, tau, skel, text_tokens,
    text_mask, frame_mask, drop_text)`. `compiler_options` go to `jax.jit` (tests use cheap
    CPU compiles). A known_mask broadcastable to (B, T, J) is broadcast on the host, so every
    mask shape shares one compiled function.
    """
    feature_dim = config.model.feature_dim
    default_steps = int(config.sampling.num_steps)
    default_scale = float(config.sampling.cfg_scale)

    def _sample(params, rng, skel, text_tokens, text_mask, frame_mask, known_values, known_mask,
                cfg_scale, noise, num_steps):
        b, t = frame_mask.shape
        j = skel.joint_mask.shape[1]
        shape = (b, t, j, feature_dim)
        x0 = jax.random.normal(rng, shape, jnp.float32) if noise is None else noise.astype(jnp.float32)
        if known_values is not None:
            known = known_mask[..., None]
            x_known = jnp.asarray(known_values, jnp.float32)
        cat = lambda a: jnp.concatenate([a, a], axis=0)
        skel2 = jax.tree.map(cat, skel)
        text2, tmask2, fmask2 = cat(text_tokens), cat(text_mask), cat(frame_mask)
        drop2 = jnp.concatenate([jnp.zeros((b,), bool), jnp.ones((b,), bool)])
        dt = 1.0 / num_steps

        def step(x, k):
            tau = k.astype(jnp.float32) * dt
            if known_values is not None:
                x = jnp.where(known, (1.0 - tau) * x0 + tau * x_known, x)
            v = model.apply({"params": params}, cat(x), jnp.full((2 * b,), tau), skel2, text2,
                            tmask2, fmask2, drop2)
            v_c, v_u = v[:b], v[b:]
            return x + dt * (v_u + cfg_scale * (v_c - v_u)), None

        x, _ = jax.lax.scan(step, x0, jnp.arange(num_steps))
        if known_values is not None:
            x = jnp.where(known, x_known, x)
        valid = frame_mask.astype(bool)[:, :, None, None] & skel.joint_mask.astype(bool)[:, None, :, None]
        return jnp.where(valid, x, 0.0)

    jitted = jax.jit(_sample, static_argnames=("num_steps",), compiler_options=compiler_options)

    def sample(params, rng, skel, text_tokens, text_mask, frame_mask, known_values=None,
               known_mask=None, cfg_scale=None, num_steps=None, noise=None):
        # Shapes first, on the host: a wrong input is one BatchError naming the field, not an
        # XLA shape error from deep inside the traced model.
        b, t, j = validate_sampler_inputs(skel, text_tokens, text_mask, frame_mask, config)
        full = (b, t, j, feature_dim)
        if noise is not None and tuple(jnp.shape(noise)) != full:
            raise BatchError(f"noise: expected shape {full}, found {tuple(jnp.shape(noise))}")
        if known_values is not None and not _broadcasts(jnp.shape(known_values), full):
            raise BatchError(f"known_values: expected shape {full} (or one that broadcasts to "
                             f"it), found {tuple(jnp.shape(known_values))}")
        scale = default_scale if cfg_scale is None else cfg_scale
        if known_values is not None:
            shape = tuple(frame_mask.shape) + (skel.joint_mask.shape[1],)
            known_mask = (jnp.ones(shape, bool) if known_mask is None
                          else jnp.broadcast_to(jnp.asarray(known_mask, bool), shape))
        return jitted(params, rng, skel, text_tokens, text_mask, frame_mask, known_values,
                      known_mask, jnp.asarray(scale, jnp.float32), noise,
                      num_steps=int(num_steps or default_steps))

    sample.jitted = jitted  # for compile counting: sample.jitted._cache_size()
    return sample


def _broadcasts(shape, target) -> bool:
    try:
        return tuple(np.broadcast_shapes(tuple(shape), tuple(target))) == tuple(target)
    except ValueError:
        return False
