"""Graph-aware attention bias (paper Sec. 3.2): B_ij^h = w_d^h . E_d(G_ij) + w_r^h . E_r(R_ij).

Lookup tables of width d_e on hop distance and relation type, projected to one scalar per head;
shared across frames, so its cost does not grow with the clip length.
"""
from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from unimate_jax.skeleton import NUM_RELATIONS


class GraphBias(nn.Module):
    """(B, J, J) hops and relations -> (B, H, J, J) float32 bias."""

    num_heads: int
    d_e: int
    max_hops: int
    # "paper": max_hops + 2 hop rows (+ pad bucket), NUM_RELATIONS rows, unbiased projections.
    # "scaled": max_hops + 1 hop rows, `num_relations` rows, each table's projection biased and
    # multiplied by a learned scalar (the released checkpoints' form; padding is masked instead).
    style: str = "paper"
    num_relations: int = 0   # 0 -> NUM_RELATIONS

    @nn.compact
    def __call__(self, hops, relations):
        scaled = self.style == "scaled"
        init = nn.with_logical_partitioning(nn.initializers.normal(stddev=0.02), ("table", None))
        e_d = self.param("E_d", init, (self.max_hops + (1 if scaled else 2), self.d_e), jnp.float32)
        e_r = self.param("E_r", init, (self.num_relations or NUM_RELATIONS, self.d_e), jnp.float32)
        proj = nn.with_logical_partitioning(nn.initializers.lecun_normal(), (None, "heads"))
        w_d = self.param("w_d", proj, (self.d_e, self.num_heads), jnp.float32)
        w_r = self.param("w_r", proj, (self.d_e, self.num_heads), jnp.float32)
        t_d, t_r = e_d @ w_d, e_r @ w_r                                  # (rows, H)
        if scaled:
            zeros = nn.with_logical_partitioning(nn.initializers.zeros_init(), ("heads",))
            scale = nn.with_logical_partitioning(nn.initializers.constant(0.02), (None,))
            t_d = (t_d + self.param("b_d", zeros, (self.num_heads,), jnp.float32)) * \
                self.param("s_d", scale, (1,), jnp.float32)
            t_r = (t_r + self.param("b_r", zeros, (self.num_heads,), jnp.float32)) * \
                self.param("s_r", scale, (1,), jnp.float32)
        # Project the tables first: identical to projecting each gathered e_d(i, j), far cheaper.
        # mode="clip": jnp.take's default fills out-of-range rows with NaN.
        bias = (jnp.take(t_d, hops, axis=0, mode="clip")
                + jnp.take(t_r, relations, axis=0, mode="clip"))
        return jnp.moveaxis(bias, -1, -3)
