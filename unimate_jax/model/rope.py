"""Rotary position embeddings: 1-D RoPE on frames and Spec-RoPE on joints (paper Sec. 3.2, App. C).

Rotation follows the appendix: channel pair (2n, 2n+1) is multiplied by
rho(theta_n) = [[cos, sin], [-sin, cos]]. Angles are shared across heads.
Spec-RoPE angle maps, theta_j = f(s_j) with s_j the joint's m Laplacian eigenvector entries:
  - `SignNetAngles`: MLP_ang(concat_n(MLP_sym(u_n(j)) + MLP_sym(-u_n(j)))), sign invariant;
  - `LinearAngles`:  theta = W s_j (Prop. 1: relative in spectral coordinates).
"""
from __future__ import annotations

import math

import flax.linen as nn
import jax.numpy as jnp


def rotate(x, angles, pairing: str = "interleaved"):
    """Applies the block-diagonal RoPE rotation.

    Args:
      x: (..., H, L, Dh) queries or keys (heads-major, as `attention.attention`).
      angles: (..., L, Dh/2), broadcast over heads.

    Written as y = C * x + S * swap_pairs(x), with C = (cos, cos) and S = (sin, -sin) per pair,
    so every operand is in x's own layout: with the stride-2 slices and the stack of the textbook
    form, XLA on CPU ran QK-norm + RoPE 1.9x slower (`bench_sampling.py` breakdown). The tables
    are angle-sized and loop-invariant in the sampler.
    """
    if pairing == "half":
        return rotate_half(x, angles)
    c, s = jnp.cos(angles), jnp.sin(angles)
    table = lambda a, b: jnp.stack([a, b], axis=-1).reshape(angles.shape[:-1] + (-1,))[..., None, :, :]
    cos, sin = table(c, c).astype(x.dtype), table(s, -s).astype(x.dtype)
    pairs = x.reshape(x.shape[:-1] + (-1, 2))
    swapped = pairs[..., ::-1].reshape(x.shape)  # (x1, x0) in each channel pair
    return cos * x + sin * swapped


def rotate_half(x, angles):
    """RoPE with channel n paired with n + Dh/2 (the released checkpoints' convention).

    y = x * (cos, cos) + (-x_hi, x_lo) * (sin, sin): pair (x_n, x_{n+Dh/2}) turns by +theta_n,
    the opposite sense of `rotate`'s pairs; both give scores that depend on angle differences.
    """
    c, s = jnp.cos(angles)[..., None, :, :], jnp.sin(angles)[..., None, :, :]
    half = x.shape[-1] // 2
    lo, hi = x[..., :half].astype(jnp.float32), x[..., half:].astype(jnp.float32)
    return jnp.concatenate([lo * c - hi * s, hi * c + lo * s], axis=-1).astype(x.dtype)


def rotate_segments(x, segments, pairing: str = "interleaved"):
    """Rotates consecutive channel blocks of x, each by its own angles.

    `segments` is a tuple of (..., L, n_i) angle arrays; block i has 2 n_i channels (the full
    attention layout gives the first block to Spec-RoPE and the second to temporal RoPE).
    """
    out, start = [], 0
    for ang in segments:
        width = 2 * ang.shape[-1]
        out.append(rotate(x[..., start:start + width], ang, pairing))
        start += width
    return jnp.concatenate(out + [x[..., start:]], axis=-1)


def temporal_angles(num_positions: int, head_dim: int, base: float = 10000.0):
    """(L, Dh/2) standard RoPE angles omega_n * position, omega_n = base^(-2n/Dh)."""
    omega = base ** (-jnp.arange(0, head_dim, 2, dtype=jnp.float32) / head_dim)
    return jnp.arange(num_positions, dtype=jnp.float32)[:, None] * omega[None, :]


class SignNetAngles(nn.Module):
    """Sign-invariant angle map: (B, J, m) eigenvectors -> (B, J, Dh/2) angles."""

    head_dim: int
    hidden: int = 32
    activation: str = "silu"   # "silu" | "gelu" (exact, erf form)
    rho_hidden: int = 0        # width of MLP_ang's hidden layer; 0 -> 2 * hidden

    @nn.compact
    def __call__(self, eigvecs):
        act = nn.silu if self.activation == "silu" else (lambda v: nn.gelu(v, approximate=False))

        def mlp_sym(u):  # shared across the m eigenvectors and both signs
            h = nn.Dense(self.hidden, name="sym_in",
                         kernel_init=nn.with_logical_partitioning(nn.initializers.lecun_normal(), (None, None)))(u)
            h = act(h)
            return nn.Dense(self.hidden, name="sym_out",
                            kernel_init=nn.with_logical_partitioning(nn.initializers.lecun_normal(), (None, None)))(h)

        u = eigvecs.astype(jnp.float32)[..., None]                      # (B, J, m, 1)
        phi = mlp_sym(jnp.stack([u, -u])).sum(0)                        # (B, J, m, hidden)
        phi = phi.reshape(phi.shape[:-2] + (-1,))
        h = act(nn.Dense(self.rho_hidden or self.hidden * 2, name="ang_in",
                         kernel_init=nn.with_logical_partitioning(nn.initializers.lecun_normal(), (None, None)))(phi))
        return nn.Dense(self.head_dim // 2, name="ang_out",
                        kernel_init=nn.with_logical_partitioning(nn.initializers.lecun_normal(), (None, None)))(h)


class LinearAngles(nn.Module):
    """theta_n(s) = omega_n^T s: (B, J, m) -> (B, J, Dh/2)."""

    head_dim: int

    @nn.compact
    def __call__(self, eigvecs):
        # Eigenvector entries are O(1/sqrt(J)); a wide init spreads the angles over a few radians.
        w = self.param("omega", nn.with_logical_partitioning(
            nn.initializers.normal(stddev=math.pi), (None, None)),
            (eigvecs.shape[-1], self.head_dim // 2), jnp.float32)
        return eigvecs.astype(jnp.float32) @ w


def spec_rope_angles(backend: str, head_dim: int, hidden: int = 32, name: str = "spec_rope",
                     activation: str = "silu", rho_hidden: int = 0) -> nn.Module:
    """The Spec-RoPE angle module for `backend` ("signnet" | "linear"): head_dim / 2 angles."""
    if backend == "signnet":
        return SignNetAngles(head_dim, hidden, activation, rho_hidden, name=name)
    if backend == "linear":
        return LinearAngles(head_dim, name=name)
    raise ValueError(f"spec_rope_backend {backend!r}; expected 'signnet' or 'linear'")
