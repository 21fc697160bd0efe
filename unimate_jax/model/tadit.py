"""TADiT: the topology-aware diffusion transformer (paper Sec. 3.2, appendix B).

v_theta(x_tau, tau, c, S):
  T_j   = MLP_fuse([MLP_jt(P(j)), MLP_pa(P(pa_j))])                 skeleton tokens (B, J, d)
  M_j^t = MLP(m_j^t) + E_depth(D_j) + E_name(name_emb_j)              motion tokens (B, T, J, d)
  Z     = [T; M]                                                     (B, T+1, J, d)
  c     = c_tau + c_text + c_topo
  N x TADiTBlock(Z, c), then the head: root token <- zero-init cross-attention over the non-root
  tokens of its frame, separate AdaLN-modulated root / non-root MLP decoders (zero-init last
  layer), skeleton slot dropped, padded joints/frames set to zero -> (B, T, J, 12).
Nothing depends on the absolute joint index: the root is found through `root_mask`.
"""
from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from unimate_jax.data.batch import SkeletonBatch
from unimate_jax.model.blocks import ACT, AttentionPool, MultiHeadAttention, TADiTBlock
from unimate_jax.model.conditioning import (AdaLNModulation, TextConditioner, TimestepEmbedder,
                                            TopologyConditioner, modulate)
from unimate_jax.model.layers import MLP, RMSNorm, dense
from unimate_jax.model.options import option
from unimate_jax.model.rope import spec_rope_angles, temporal_angles
from unimate_jax.model.toy import toy_inputs

DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}


class TADiT(nn.Module):
    """The velocity network. `config` is the model section (see `unimate_jax.model.config`)."""

    config: Any

    @nn.compact
    def __call__(self, x_tau, tau, skel: SkeletonBatch, text_tokens, text_mask, frame_mask,
                 drop_text, return_attention: bool = False):
        """Args:
          x_tau: (B, T, J, 12) noisy features; tau: (B,) flow time in [0, 1].
          skel: SkeletonBatch padded to J joints.
          text_tokens: (B, L, Dt), text_mask: (B, L) bool, frame_mask: (B, T) bool.
          drop_text: (B,) bool, true -> null text embedding (CFG).
        Returns:
          (B, T, J, 12) float32 velocity, zero on padded joints and frames.
        """
        cfg = self.config
        dt = DTYPES[cfg.dtype]
        d, hd = cfg.d_model, cfg.d_model // cfg.num_heads
        b, t, j, _ = x_tau.shape
        joint_mask = skel.joint_mask.astype(bool)
        root_mask = skel.root_mask.astype(bool)

        # ---- tokens
        rest = skel.rest_positions.astype(dt)
        p_j = MLP(d, dtype=dt, name="mlp_jt")(rest)
        p_pa = MLP(d, dtype=dt, name="mlp_pa")(skel.parent_rest_positions.astype(dt))
        skel_tokens = MLP(d, dtype=dt, in_axis="embed", name="mlp_fuse")(jnp.concatenate([p_j, p_pa], -1))
        root_rows = root_mask[:, :, None]
        if option(cfg, "root_embedders"):
            # The root has no parent: its own MLP on its rest vector, no fusion.
            skel_tokens = jnp.where(root_rows, MLP(d, dtype=dt, name="mlp_root_rest")(rest), skel_tokens)
        depth_emb = nn.Embed(cfg.max_depth + 1, d, dtype=dt, param_dtype=jnp.float32, name="E_depth",
                             embedding_init=nn.with_logical_partitioning(
                                 nn.initializers.normal(stddev=0.02), ("table", "embed")))
        per_joint = depth_emb(jnp.clip(skel.depths, 0, cfg.max_depth))          # (B, J, d)
        if cfg.use_name_embedding:
            per_joint = per_joint + dense(d, (None, "embed"), name="E_name", dtype=dt)(skel.name_emb.astype(dt))
        motion = MLP(d, dtype=dt, name="mlp_motion")(x_tau.astype(dt))
        if option(cfg, "root_embedders"):
            # Only the root rows: (B, T, 12), not every token (one root per skeleton).
            x_root = root_rows_of(x_tau.astype(dt), root_mask)
            motion = jnp.where(root_rows[:, None], MLP(d, dtype=dt, name="mlp_root_motion")(x_root)[:, :, None],
                               motion)
        motion = motion + per_joint[:, None]
        skel_row = skel_tokens + per_joint if option(cfg, "embed_skeleton_row") else skel_tokens
        z = jnp.concatenate([skel_row[:, None], motion], axis=1)                # (B, T+1, J, d)
        z = nn.with_logical_constraint(z, ACT)

        # ---- global condition c = c_tau + c_text + c_topo
        c = TimestepEmbedder(d, dt, option(cfg, "time_freq_dim"), option(cfg, "time_scale"),
                             name="t_embed")(tau).astype(jnp.float32)
        c_text, text_ctx, ctx_mask = TextConditioner(d, dt, option(cfg, "text_null"), name="text")(
            text_tokens.astype(dt), text_mask.astype(bool), drop_text.astype(bool))
        if option(cfg, "text_adaln"):
            c = c + c_text
        if cfg.use_topo_conditioner:
            pool = (AttentionPool(d, cfg.n_q, dtype=dt, name="topo") if option(cfg, "topo_style") == "pma"
                    else TopologyConditioner(d, cfg.n_q, dt, name="topo"))
            c = c + pool(skel_tokens, joint_mask)

        # ---- positions: Spec-RoPE angles on joints (shared by all blocks), 1-D RoPE on frames
        full = option(cfg, "attention_layout") == "full"
        # The full layout splits each head: first half Spec-RoPE, second half temporal RoPE.
        rope_dim = hd // 2 if full else hd
        joint_angles = None
        if cfg.use_spec_rope:
            joint_angles = spec_rope_angles(cfg.spec_rope_backend, rope_dim, cfg.signnet_hidden,
                                            activation=option(cfg, "signnet_activation"),
                                            rho_hidden=option(cfg, "signnet_rho_hidden"))(skel.eigvecs)
        time_angles = temporal_angles(t + 1, rope_dim, cfg.rope_base)
        frame_valid = jnp.concatenate([jnp.ones((b, 1), bool), frame_mask.astype(bool)], axis=1)
        if full:  # per-token angle blocks over the flattened (frame, joint) axis
            n = rope_dim // 2
            tok_time = jnp.broadcast_to(time_angles[:, None], (t + 1, j, n)).reshape(1, -1, n)
            # Without Spec-RoPE the first half of each head is left unrotated.
            tok_joint = jnp.zeros((b, 1, j, n)) if joint_angles is None else joint_angles[:, None]
            joint_angles = (jnp.broadcast_to(tok_joint, (b, t + 1, j, n)).reshape(b, -1, n), tok_time)

        for i in range(cfg.num_blocks):
            z = TADiTBlock(cfg, dt, name=f"block_{i}")(
                z, c, joint_angles, time_angles, skel.hops, skel.relations, joint_mask, frame_valid,
                text_ctx, ctx_mask, return_attention)

        # ---- output head. The skeleton slot is dropped first: decoding it and discarding the
        # result (the paper's order) gives the same output for more work.
        z = z[:, 1:]
        if option(cfg, "head_style") == "shared":
            out = self._shared_head(z, c, root_mask, joint_mask, dt)
        else:
            out = self._paper_head(z, c, root_mask, joint_mask, dt, return_attention)
        out = out.astype(jnp.float32)
        if not option(cfg, "zero_padded_outputs"):
            return out
        valid = frame_mask.astype(bool)[:, :, None] & joint_mask[:, None, :]
        return jnp.where(valid[..., None], out, 0.0)

    def _paper_head(self, z, c, root_mask, joint_mask, dt, return_attention):
        """Paper head: root cross-attention (QK-norm, num_heads), then per-decoder AdaLN + MLP."""
        cfg = self.config
        d = cfg.d_model
        hn = RMSNorm(name="head_norm")(z)
        root_tok = root_rows_of(hn, root_mask)[:, :, None]
        nonroot = joint_mask & ~root_mask
        ca = MultiHeadAttention(cfg.num_heads, d, impl=cfg.attention_impl, dtype=dt, zero_out=True,
                                name="root_cross_attn")(
            root_tok, hn, mask=nonroot[:, None, None, None, :], return_attention=return_attention)
        # A one-joint skeleton has no non-root keys: skip the update instead of attending to padding.
        has_nonroot = jnp.any(nonroot, axis=-1)[:, None, None]
        # The update touches only the root rows, so the root decoder runs on those alone (B, T, d)
        # and the joint decoder on z as it was.
        z_root = root_rows_of(z, root_mask) + jnp.where(has_nonroot, ca[:, :, 0], 0).astype(z.dtype)

        def decoder(name, x):
            shift, scale = AdaLNModulation(d, 2, dt, name=f"{name}_adaln")(c)
            x = modulate(RMSNorm(use_scale=False, name=f"{name}_norm")(x), shift, scale)
            return MLP(cfg.feature_dim, hidden=d, dtype=dt, in_axis="embed", zero_out=True,
                       name=f"{name}_decoder")(x)

        return jnp.where(root_mask[:, None, :, None], decoder("root", z_root)[:, :, None], decoder("joint", z))

    def _shared_head(self, z, c, root_mask, joint_mask, dt):
        """Released head: one modulation of RMSNorm(z) for every token, then the root row adds a
        4-head cross-attention over the non-root joints of its frame (RMSNormed queries and keys,
        the modulated tokens as values), then separate root / joint MLPs. z (B, T, J, d)."""
        cfg = self.config
        d = cfg.d_model
        shift, scale = AdaLNModulation(d, 2, dt, act=option(cfg, "adaln_act"), name="head_adaln")(c)
        h = modulate(RMSNorm(name="head_norm")(z), shift, scale)
        root_tok = root_rows_of(h, root_mask)[:, :, None]
        nonroot = joint_mask & ~root_mask
        ca = MultiHeadAttention(4, d, impl=cfg.attention_impl, dtype=dt, zero_out=True, qk_norm=False,
                                name="root_cross_attn")(
            RMSNorm(name="root_norm_q")(root_tok), RMSNorm(name="root_norm_kv")(h),
            mask=nonroot[:, None, None, None, :], x_v=h)
        # The cross-attention updates only the root rows: the root MLP runs on those (B, T, d).
        h_root = (root_tok + ca.astype(h.dtype))[:, :, 0]
        mlp = lambda name: MLP(cfg.feature_dim, hidden=d, dtype=dt, in_axis="embed", zero_out=True, name=name)
        return jnp.where(root_mask[:, None, :, None], mlp("root_decoder")(h_root)[:, :, None],
                         mlp("joint_decoder")(h))


def root_rows_of(x, root_mask):
    """The root joint's rows of x (B, T, J, ...) -> (B, T, ...); root_mask (B, J) has one root."""
    return jnp.einsum("btj...,bj->bt...", x, root_mask.astype(x.dtype))


def example_inputs(model_config, batch: int = 1, frames: int | None = None,
                   joints: int | None = None, text_len: int = 8, seed: int = 0):
    """Well-formed random inputs (numpy) for init, FLOP counts and benchmarks; see `toy.toy_inputs`."""
    return toy_inputs(model_config, batch, frames, joints, text_len, seed)


def init_params(model: TADiT, rng, joints: int | None = None):
    """Unboxed float32 params (shapes do not depend on B, T or J)."""
    args = example_inputs(model.config, batch=1, frames=2, joints=joints)
    # Jitted (eager init dispatches hundreds of tiny ops one by one), and on CPU compiled without
    # the expensive LLVM passes: init runs once, and its ~100 RNG calls otherwise take ~4x longer
    # to compile than to run.
    lowered = jax.jit(model.init).lower(rng, *args)
    opts = _FAST_COMPILE if jax.default_backend() == "cpu" else None
    return nn.unbox(lowered.compile(compiler_options=opts)(rng, *args)["params"])


_FAST_COMPILE = {"xla_llvm_disable_expensive_passes": True, "xla_backend_optimization_level": 0}


def param_shapes(model: TADiT):
    """Params as ShapeDtypeStructs, without allocating them."""
    args = example_inputs(model.config, batch=1, frames=2)
    return nn.unbox(jax.eval_shape(lambda r: model.init(r, *args), jax.random.key(0))["params"])
