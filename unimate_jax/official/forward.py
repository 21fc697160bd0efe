"""The official denoiser's call on our TADiT: numpy in, numpy out, in the official layout.

Official tensors are (B, J, 12, T) with the conditioning in a dict of official names; ours are
(B, T, J, 12) with a SkeletonBatch. `apply` converts at this boundary and is jittable (the
sampler calls it inside its own jit, CFG halves as one 2B batch with a per-row `force_mask`);
`forward` is the jitted numpy entry point of the parity checks.
"""
from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np

from unimate_jax.config_loading import model_section
from unimate_jax.data.batch import SkeletonBatch
from unimate_jax.model.tadit import TADiT

# The conditioning entries the denoiser reads (others, e.g. edge lists or names, are ignored).
COND_KEYS = ("tpos_first_frame", "tpos_first_frame_parents", "n_joints", "motion_length",
             "joint_depths", "joint_relations", "graph_dist", "spectral_feats", "joint_names_emb",
             "caption_emb", "caption_tokens", "caption_mask")
_INT_KEYS = {"n_joints", "motion_length", "joint_depths", "joint_relations", "graph_dist"}


def model_inputs(model_cfg, x, t, cond: dict, force_mask=False):
    """Official (x (B, J, 12, T), t (B,), cond) -> TADiT's positional inputs (jnp, traceable)."""
    b, j, _, frames = x.shape
    joint_idx = jnp.arange(j)
    joint_mask = joint_idx[None, :] < cond["n_joints"].reshape(b, 1)
    root_mask = jnp.broadcast_to(joint_idx[None, :] == 0, (b, j))     # the official root is slot 0
    if "motion_length" in cond:
        frame_mask = jnp.arange(frames)[None, :] < cond["motion_length"].reshape(b, 1)
    else:
        frame_mask = jnp.ones((b, frames), bool)
    rest = cond["tpos_first_frame"].astype(jnp.float32)
    names = cond.get("joint_names_emb")
    if names is None:
        names = jnp.zeros((b, j, model_cfg.name_dim), jnp.float32)
    skel = SkeletonBatch(
        rest_positions=rest,
        parent_rest_positions=cond.get("tpos_first_frame_parents", jnp.zeros_like(rest)).astype(jnp.float32),
        relations=cond["joint_relations"].astype(jnp.int32), hops=cond["graph_dist"].astype(jnp.int32),
        depths=jnp.clip(cond["joint_depths"].astype(jnp.int32), 0, model_cfg.max_depth),
        name_emb=names.astype(jnp.float32), eigvecs=cond["spectral_feats"].astype(jnp.float32),
        joint_mask=joint_mask, root_mask=root_mask)
    drop = jnp.broadcast_to(jnp.asarray(force_mask, bool), (b,))
    cross = model_cfg.text_conditioning == "cross_attention"
    if cross and "caption_tokens" in cond:
        tokens = cond["caption_tokens"].astype(jnp.float32)
        mask = cond.get("caption_mask")
        mask = jnp.ones(tokens.shape[:2], bool) if mask is None else mask.astype(bool)
    elif "caption_emb" in cond:      # the pooled caption as a one-token memory / the AdaLN vector
        tokens = cond["caption_emb"].astype(jnp.float32)[:, None]
        mask = jnp.ones((b, 1), bool)
    else:                            # no caption at all: the model's unconditional input
        tokens = jnp.zeros((b, 1, model_cfg.text_dim), jnp.float32)
        mask = jnp.ones((b, 1), bool)
        drop = jnp.ones((b,), bool)
    x_ours = jnp.transpose(x.astype(jnp.float32), (0, 3, 1, 2))    # (B, T, J, 12)
    return x_ours, t.astype(jnp.float32).reshape(b), skel, tokens, mask, frame_mask, drop


def apply(params, model_cfg, x, t, cond: dict, force_mask=False):
    """The official denoiser output (B, J, 12, T) for x (B, J, 12, T), flow times t (B,) and the
    cond dict (jnp arrays). `force_mask`: a bool or (B,) bools, true -> unconditional (CFG)."""
    cond = {k: v for k, v in cond.items() if k in COND_KEYS}
    out = TADiT(model_cfg).apply({"params": params}, *model_inputs(model_cfg, x, t, cond, force_mask))
    return jnp.transpose(out, (0, 2, 3, 1))


_JITTED: dict = {}   # model-config JSON -> jitted apply (one compile per config and shapes)


def _jitted(mc):
    key = json.dumps(mc.to_dict(), sort_keys=True, default=list)
    if key not in _JITTED:
        _JITTED[key] = jax.jit(lambda params, x, t, cond, force_mask: apply(params, mc, x, t, cond, force_mask))
    return _JITTED[key]


def forward(model, x, timesteps, cond: dict, force_mask=False) -> np.ndarray:
    """The official `denoiser(x, timesteps, cond, force_mask)` on a converted model (numpy).

    model: an `OfficialModel` (or anything with `config` and `params`); x (B, J, 12, T); timesteps
    (B,) flow times in [0, 1]; cond keyed by official names (extra keys ignored).
    """
    mc = model_section(model.config)
    arrays = {}
    for k in COND_KEYS:
        if k in cond and cond[k] is not None:
            v = np.asarray(cond[k])
            arrays[k] = jnp.asarray(v.astype(np.int32) if k in _INT_KEYS else
                                    (v.astype(bool) if k == "caption_mask" else v.astype(np.float32)))
    fn = _jitted(mc)
    out = fn(model.params, jnp.asarray(np.asarray(x, np.float32)), jnp.asarray(np.asarray(timesteps, np.float32)),
             arrays, jnp.asarray(np.asarray(force_mask, bool)))
    return np.asarray(out)
