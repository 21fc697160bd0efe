"""The official sampler on converted models: our Dopri5 against torchdiffeq, Euler / CFG / dopri5
parity on the official fixtures."""
from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from unimate_jax.dopri5 import dopri5, stats_to_dict
from unimate_jax.official.sample import (SampleError, default_slot_multiple, sample, time_grid,
                                         trim_cond, trimmed_slots)

DATA = pathlib.Path(__file__).parent / "data" / "official"
FAMILIES = ("mixamo_f60", "uniml3d_f60_preview", "uniml3d_f60_v2", "uniml3d_f60_v2_full_cross_attn")

# Vector fields written with + - * only, so torch and XLA evaluate them identically up to the
# fused multiply-adds XLA may use.
FIELDS = {
    "cubic": lambda t, y: -(y * (t + 1.0)) * 0.7 + 0.5 * t * t - 0.1 * (y * y * y),
    "fast": lambda t, y: -4.0 * y * (1.0 + 2.0 * t) + 6.0 * t * t * (1.0 - 0.1 * y * y),
}


@pytest.mark.parametrize("field", sorted(FIELDS))
@pytest.mark.parametrize("atol,rtol", [(1e-6, 1e-3), (1e-8, 1e-6)])
def test_dopri5_steps_as_torchdiffeq(field, atol, rtol):
    torch = pytest.importorskip("torch")
    torchdiffeq = pytest.importorskip("torchdiffeq")
    f = FIELDS[field]
    y0 = np.random.default_rng(0).standard_normal((2, 5, 12, 7)).astype(np.float32)
    calls = []

    def ft(t, y):
        calls.append(float(t))
        return f(t, y)

    grid = time_grid(50)
    ref = torchdiffeq.odeint(ft, torch.from_numpy(y0), torch.from_numpy(grid), method="dopri5",
                             atol=[atol], rtol=[rtol]).numpy()
    ys, st = jax.jit(lambda y: dopri5(f, y, jnp.asarray(grid), atol=atol, rtol=rtol))(y0)
    st = stats_to_dict(st)
    assert st["nfe"] == len(calls) and not st["failed"]
    assert st["t_end"] == pytest.approx(max(calls), rel=1e-2)
    err = np.abs(np.asarray(ys) - ref).max() / np.abs(ref).max()
    assert err < 10 * rtol, err


def test_dopri5_overshoots_and_interpolates():
    """A constant velocity: every step grows 10x, the last ends far past t = 1, and the value at
    1 (and every saved time) is read from the interpolant exactly."""
    v = np.linspace(-1, 1, 24, dtype=np.float32).reshape(2, 12)
    y0 = np.ones((2, 12), np.float32)
    ts = time_grid(50)
    ys, st = jax.jit(lambda y: dopri5(lambda t, y: jnp.asarray(v) * (1.0 + 0 * t), y, jnp.asarray(ts)))(y0)
    st = stats_to_dict(st)
    assert st["t_end"] > 1.1 and st["rejected"] == 0 and st["nfe"] == 2 + 6 * st["accepted"]
    np.testing.assert_allclose(np.asarray(ys), y0[None] + ts[:, None, None] * v[None], atol=1e-5)


def test_time_grid_is_torch_linspace():
    torch = pytest.importorskip("torch")
    for n in (2, 10, 50, 51):
        np.testing.assert_array_equal(time_grid(n), torch.linspace(0, 1, n).numpy())


def test_sampler_refuses_bad_arguments():
    for kw in [dict(solver="rk4"), dict(cfg_scale=0.5), dict(num_steps=1)]:
        with pytest.raises(SampleError):
            sample(None, {}, np.zeros((1, 2, 12, 3), np.float32), **kw)


def _fixture(family, tmp_path):
    if not (DATA / family / "config.json").is_file():
        pytest.skip(f"fixture {family} not generated")
    from unimate_jax.official.convert import convert
    from unimate_jax.official.model_file import load

    model = load(convert(DATA / family, tmp_path / "m.npz"))
    z = np.load(DATA / f"{family}.npz")
    cond = {k[5:]: z[k] for k in z.files if k.startswith("cond.")}
    b, j, _, frames = z["noise"].shape
    valid = (np.arange(j)[None, :] < cond["n_joints"][:, None])[:, :, None, None]
    if "motion_length" in cond:
        valid = valid & (np.arange(frames)[None, :] < cond["motion_length"][:, None])[:, None, None, :]
    return model, z, cond, np.broadcast_to(valid, z["noise"].shape)


def test_trimmed_slots_round_by_backend():
    cond = {"n_joints": np.array([41, 17]), "graph_dist": np.zeros((2, 71, 71)),
            "joint_depths": np.zeros((2, 71)), "caption_emb": np.zeros((2, 768))}
    # CPU: the exact count (a compile costs seconds, a v2 clip minutes); else multiples of 8.
    assert default_slot_multiple() == (1 if jax.default_backend() == "cpu" else 8)
    assert trimmed_slots(cond, 71, 1) == 41 and trimmed_slots(cond, 71, 8) == 48
    assert trimmed_slots(cond, 44, 8) == 44 and trimmed_slots(cond, 71, None) == 71
    assert trimmed_slots(cond, 71) == trimmed_slots(cond, 71, default_slot_multiple())
    cut = trim_cond(cond, 41)
    assert cut["graph_dist"].shape == (2, 41, 41) and cut["joint_depths"].shape == (2, 41)
    assert cut["caption_emb"].shape == (2, 768)          # no slot axis: untouched


def _rel(got, want, valid):
    return np.abs(np.where(valid, got - want, 0)).max() / np.abs(np.where(valid, want, 0)).max()


@pytest.mark.parametrize("family", FAMILIES)
def test_euler_matches_official(tmp_path, family):
    model, z, cond, valid = _fixture(family, tmp_path)
    # Only the slots up to the batch's largest rig are integrated (a multiple of 1: no rounding
    # up, so the fixtures' padded slots are really cut); the valid joints do not depend on the
    # others.
    got, info = sample(model, cond, z["noise"], cfg_scale=3.0, solver="euler", return_info=True,
                       slot_multiple=1)
    assert info["nfe"] == int(z["euler_nfe"]) == 49 and info["forwards"] == 98
    assert info["slots"] == cond["n_joints"].max() < z["noise"].shape[1]
    assert _rel(got, z["euler"], valid) < 1e-3
    got1 = sample(model, cond, z["noise"], cfg_scale=1.0, solver="euler")
    assert _rel(got1, z["euler_cfg1"], valid) < 1e-3
    # the unconditional sample is a different one (cfg 1 really drops the caption)
    assert _rel(got1, z["euler"], valid) > 1e-2


@pytest.mark.parametrize("family", FAMILIES)
def test_dopri5_matches_official(tmp_path, family):
    model, z, cond, valid = _fixture(family, tmp_path)
    got, info = sample(model, cond, z["noise"], cfg_scale=3.0, solver="dopri5", return_info=True)
    assert info["nfe"] == int(z["dopri5_nfe"]) and info["forwards"] == 2 * info["nfe"]
    # both ran their last step past t = 1 and interpolated there
    assert info["t_end"] > 1.0 and float(np.max(z["dopri5_ts"])) > 1.0
    # The official solver's own tolerance-scale difference: its default against tight tolerances.
    # Step sizes are set by error estimates near float32 rounding (the model's own rounding
    # differs between torch and XLA), so the two solvers' steps differ at that scale.
    scale = _rel(z["dopri5"], z["dopri5_tight"], valid)
    # Measured: ours vs the official dopri5 at 0.06-1.06 times that difference (mixamo_f60
    # 2.8e-3 against 2.7e-3; v2 4.5e-5 against 7.3e-4).
    assert _rel(got, z["dopri5"], valid) < 2 * scale
    assert _rel(got, z["dopri5_tight"], valid) < 2 * scale
