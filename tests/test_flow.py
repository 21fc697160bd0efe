"""Flow-matching path and losses (paper App. B.4)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from unimate_jax import flow
from unimate_jax.motion import FeatureStats
from unimate_jax.data.batch import Batch, MotionBatch
from unimate_jax.model.tadit import TADiT, init_params
from unimate_jax.model.toy import perturb_zero_params, toy_skeleton_batch
from unimate_jax.rotations import matrix_to_rot6d

ROOT = Path(__file__).resolve().parents[1]
FAST = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


def fast_jit(fn, **kw):
    return jax.jit(fn, compiler_options=FAST if jax.default_backend() == "cpu" else None, **kw)


def load_tiny(variant=""):
    spec = importlib.util.spec_from_file_location("tiny_config", ROOT / "configs/tiny.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.get_config(variant)


def axis_angle_matrix(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_linear_path_and_target():
    rng = np.random.default_rng(0)
    x0, x1 = (jnp.asarray(rng.normal(size=(3, 4, 2, 12)), jnp.float32) for _ in range(2))
    np.testing.assert_allclose(flow.interpolate(x0, x1, jnp.zeros(3)), x0)
    np.testing.assert_allclose(flow.interpolate(x0, x1, jnp.ones(3)), x1)
    tau = jnp.array([0.1, 0.5, 0.9])
    d = (flow.interpolate(x0, x1, tau + 1e-2) - flow.interpolate(x0, x1, tau)) / 1e-2
    np.testing.assert_allclose(d, flow.target_velocity(x0, x1), atol=1e-3)
    # the one-step estimate with the true velocity recovers x1 exactly
    x_tau = flow.interpolate(x0, x1, tau)
    np.testing.assert_allclose(flow.denoise(x_tau, x1 - x0, tau), x1, atol=1e-5)


def test_masked_mse_ignores_padding():
    rng = np.random.default_rng(0)
    v, t = rng.normal(size=(2, 3, 4, 12)), rng.normal(size=(2, 3, 4, 12))
    valid = np.zeros((2, 3, 4), bool)
    valid[0, :2, :3] = True
    valid[1, :, :1] = True
    # the paper's per-sample mean: sample 0 (6 valid entries) weighs as much as sample 1 (3)
    per = [((v[i] - t[i]) ** 2)[valid[i]].mean() for i in range(2)]
    np.testing.assert_allclose(flow.masked_mse(jnp.asarray(v), jnp.asarray(t), valid), np.mean(per), rtol=1e-5)
    token = ((v - t) ** 2)[valid].sum() / (valid.sum() * 12)
    np.testing.assert_allclose(flow.masked_mse(jnp.asarray(v), jnp.asarray(t), valid, "token"), token, rtol=1e-5)
    assert abs(np.mean(per) - token) > 1e-3
    v2 = np.where(valid[..., None], v, 1e6)
    np.testing.assert_allclose(flow.masked_mse(jnp.asarray(v2), jnp.asarray(t), valid), np.mean(per), rtol=1e-5)
    # a sample without valid entries (all padding) does not count
    none = np.concatenate([valid, np.zeros((1, 3, 4), bool)])
    v3, t3 = np.concatenate([v, v[:1] + 5.0]), np.concatenate([t, t[:1]])
    np.testing.assert_allclose(flow.masked_mse(jnp.asarray(v3), jnp.asarray(t3), none), np.mean(per), rtol=1e-5)


def test_geodesic_loss_is_the_rotation_angle_and_uses_denormalised_channels():
    angles = np.array([0.0, 0.3, 1.2, 2.9])
    base = axis_angle_matrix([0.2, 1.0, -0.4], 0.7)
    a = np.stack([base @ axis_angle_matrix([1.0, 0.5, 0.3], th) for th in angles])
    x1 = np.zeros((1, 4, 1, 12), np.float32)
    x1_hat = np.zeros((1, 4, 1, 12), np.float32)
    x1[0, :, 0, 3:9] = matrix_to_rot6d(np.broadcast_to(base, (4, 3, 3)))
    x1_hat[0, :, 0, 3:9] = matrix_to_rot6d(a)
    valid = np.array([[[True], [True], [True], [False]]])
    for k in range(4):  # one valid frame at a time: the loss is that frame's angle
        one = np.zeros_like(valid)
        one[0, k] = True
        np.testing.assert_allclose(flow.geodesic_loss(x1_hat, x1, one, eps=1e-7), angles[k], atol=2e-3)
    np.testing.assert_allclose(flow.geodesic_loss(x1_hat, x1, valid), angles[:3].mean(), atol=2e-3)
    # Normalised features: without the stats the 6-D channels are not rotations any more.
    mean = np.linspace(-0.5, 0.5, 12).astype(np.float32)
    std = np.linspace(0.5, 2.0, 12).astype(np.float32)
    stats = FeatureStats(root_mean=mean * 2, root_std=std * 3, joint_mean=mean, joint_std=std)  # root = joint 0
    n_hat, n1 = (x1_hat - mean * 2) / (std * 3), (x1 - mean * 2) / (std * 3)
    de = lambda x: stats.denormalize(jnp.asarray(x))
    np.testing.assert_allclose(flow.geodesic_loss(de(n_hat), de(n1), valid), angles[:3].mean(), atol=2e-3)
    assert abs(float(flow.geodesic_loss(n_hat, n1, valid)) - angles[:3].mean()) > 1e-2


def test_smoothness_uses_consecutive_valid_frames_only():
    x = np.zeros((1, 5, 2, 12), np.float32)
    x[0, :, 0, 9] = [0.0, 1.0, 3.0, 6.0, 100.0]      # frame 4 is padding
    valid = np.array([[True, True, True, True, False]])[:, :, None] & np.array([[True, False]])[:, None, :]
    x[0, :, 1, 9:] = 50.0 * np.arange(5)[:, None]      # padded joint
    ref = (1.0 + 4.0 + 9.0) / (3 * 3)
    np.testing.assert_allclose(flow.smoothness_loss(jnp.asarray(x), valid), ref, rtol=1e-6)


@pytest.fixture(scope="module")
def setup():
    cfg = load_tiny()
    model = TADiT(cfg.model)
    params = init_params(model, jax.random.key(0))
    params = perturb_zero_params(params, seed=1)  # open the zero-init head and gates
    rng = np.random.default_rng(0)
    skel = toy_skeleton_batch([[0, 0, 1, 1, 2], [0, 0, 0]], 8, cfg.model)
    x1 = rng.normal(size=(2, 6, 8, 12)).astype(np.float32) * skel.joint_mask[:, None, :, None]
    motion = MotionBatch(x1=x1, frame_mask=np.array([[True] * 6, [True] * 4 + [False] * 2]),
                         text_tokens=rng.normal(size=(2, 3, cfg.model.text_dim)).astype(np.float32),
                         text_mask=np.ones((2, 3), bool))
    return cfg, model, params, Batch(skeleton=skel, motion=motion)


def test_loss_fn_terms_and_cfg_dropout(setup):
    cfg, model, params, batch = setup

    def loss(p_uncond, text_scale):
        c = load_tiny()
        c.flow.p_uncond = p_uncond
        motion = batch.motion.replace(text_tokens=batch.motion.text_tokens * text_scale)
        return flow.loss_fn(params, model.apply, batch.replace(motion=motion), jax.random.key(3), c)

    fn = fast_jit(loss, static_argnums=0)
    total, m = fn(0.0, 1.0)
    assert set(m) == {"mse", "geo", "smooth", "total"}
    np.testing.assert_allclose(total, m["mse"] + 0.5 * m["geo"] + 0.1 * m["smooth"], rtol=1e-6)
    assert all(np.isfinite(float(v)) and float(v) > 0 for v in m.values())
    assert abs(float(fn(0.0, -2.0)[0]) - float(total)) > 1e-4          # text is used ...
    np.testing.assert_allclose(fn(1.0, -2.0)[0], fn(1.0, 1.0)[0], rtol=1e-6)  # ... unless dropped
    grads = fast_jit(jax.grad(lambda p: flow.loss_fn(p, model.apply, batch, jax.random.key(3), cfg)[0]))(params)
    norms = [float(jnp.abs(g).max()) for g in jax.tree.leaves(grads)]
    assert all(np.isfinite(norms)) and max(norms) > 0
