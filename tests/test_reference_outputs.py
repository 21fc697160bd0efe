"""The optimised TADiT forward and sampler against outputs of the implementation before them.

`tests/data/tadit_reference.npz` holds the forward and a 4-step CFG sampler call with known
values, made with the implementation of commit 015306c (attention in the (*batch, L, H, Dh)
layout, mask applied with `where`, softmax before the value matmul) from the inputs rebuilt below
(regenerated 2026-12-17 with machine-independent eigenvectors, same code). Every later speed-up
(layouts, additive masks, deferred normalisation, hoisting) must reproduce them to float tolerance.
"""
from __future__ import annotations

from pathlib import Path

import jax
import numpy as np
import pytest
from flax import traverse_util

from unimate_jax.config_loading import load_config
from unimate_jax.model.tadit import TADiT, example_inputs, init_params
from unimate_jax.sampling import make_sampler

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = np.load(Path(__file__).parent / "data" / "tadit_reference.npz")


def _case(variant: str):
    """Params (init seed 0 + a fixed perturbation, so no AdaLN-Zero gate is zero) and inputs with
    padded joints, frames and text tokens, and one CFG-dropped row."""
    cfg = load_config(str(ROOT / "configs/tiny.py") + (":" + variant if variant else ""))
    model = TADiT(cfg.model)
    flat = traverse_util.flatten_dict(init_params(model, jax.random.key(0), joints=16), sep="/")
    rng = np.random.default_rng(1)
    flat = {k: np.asarray(v) + 0.05 * rng.standard_normal(v.shape).astype(np.float32) for k, v in flat.items()}
    x, tau, skel, text, tmask, fmask, drop = example_inputs(cfg.model, 2, 8, 16, seed=3)
    skel = skel.replace(joint_mask=skel.joint_mask & (np.arange(16) < np.array([[11], [16]])))
    # Eigenvectors from a seeded RNG, not LAPACK: the toy trees have repeated Laplacian
    # eigenvalues, whose eigenvector basis differs between CPUs (AMD vs Intel BLAS kernels).
    eig = np.random.default_rng(2).standard_normal(np.shape(skel.eigvecs)).astype(np.float32)
    skel = skel.replace(eigvecs=np.where(np.asarray(skel.joint_mask)[..., None], eig, 0.0).astype(np.float32))
    fmask = fmask & (np.arange(8) < np.array([[6], [8]]))
    tmask = tmask & (np.arange(tmask.shape[1]) < np.array([[3], [5]]))
    return cfg, model, traverse_util.unflatten_dict(flat, sep="/"), (x, tau, skel, text, tmask, fmask,
                                                                    np.array([False, True]))


@pytest.mark.parametrize("variant", ["", "cross_attention"])
def test_forward_and_sampler_match_reference(variant):
    cfg, model, params, (x, tau, skel, text, tmask, fmask, drop) = _case(variant)
    tag = variant or "base"
    y = jax.jit(model.apply)({"params": params}, x, tau, skel, text, tmask, fmask, drop)
    np.testing.assert_allclose(np.asarray(y), REFERENCE[f"{tag}/forward"], atol=2e-5, rtol=1e-4)
    known_mask = np.zeros((2, 8, 16), bool)
    known_mask[:, 0] = True
    known_mask[0, :, 2] = True
    s = make_sampler(model, cfg)(params, jax.random.key(5), skel, text, tmask, fmask,
                                 known_values=np.asarray(x) * 0.5, known_mask=known_mask,
                                 cfg_scale=2.5, num_steps=4)
    np.testing.assert_allclose(np.asarray(s), REFERENCE[f"{tag}/sample"], atol=1e-4, rtol=1e-4)
