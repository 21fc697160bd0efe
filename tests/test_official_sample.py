"""The official sampler on converted models: Euler / CFG / dopri5 / replacement parity on the
official fixtures (the solvers themselves: tests/test_solver.py)."""
from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from unimate_jax.official.sample import SampleError, sample, trim_cond, trimmed_slots
from unimate_jax.solver import default_slot_multiple

DATA = pathlib.Path(__file__).parent / "data" / "official"
FAMILIES = ("mixamo_f60", "uniml3d_f60_preview", "uniml3d_f60_v2", "uniml3d_f60_v2_full_cross_attn")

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
