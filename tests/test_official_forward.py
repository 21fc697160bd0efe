"""The released UniMate families on our TADiT: parity with the official denoiser, and the
release's architecture options on their own (no torch needed: the fixtures are committed data).

Fixtures (tests/data/official/, from make_fixtures.py): per family an official experiment folder
with random weights and `<family>.npz` holding the official inputs and outputs.
"""
from __future__ import annotations

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from unimate_jax.official import (FamilyError, OfficialModel, ParamsError, family_name, forward,
                                  from_state_dict, model_config, state_dict_shapes)
from unimate_jax.official.checkpoint import read_state_dict
from unimate_jax.model.rope import rotate, rotate_half, rotate_segments

DATA = pathlib.Path(__file__).parent / "data" / "official"
FAMILIES = ("mixamo_f60", "uniml3d_f60_preview", "uniml3d_f60_v2", "uniml3d_f60_v2_full_cross_attn")
CONFIGS = pathlib.Path(__file__).parents[1] / "configs" / "released"


def _official_json(family):
    return json.loads((DATA / family / "config.json").read_text())


def _checkpoint(family):
    return next((DATA / family / "checkpoints").glob("checkpoint_step_*.pt"))


@pytest.fixture(scope="session")
def families():
    """family -> (config, EMA state dict, raw state dict, npz dict)."""
    out = {}
    for fam in FAMILIES:
        cfg = model_config(_official_json(fam))
        ema = read_state_dict(_checkpoint(fam)).tensors
        raw = read_state_dict(_checkpoint(fam), raw_weights=True).tensors
        with np.load(DATA / f"{fam}.npz") as z:
            arrays = {k: z[k] for k in z.files}
        out[fam] = (cfg, ema, raw, arrays)
    return out


def _cond(arrays):
    return {k[len("cond."):]: v for k, v in arrays.items() if k.startswith("cond.")}


def _rel_error(ours, ref, cond):
    """max |ours - ref| / max |ref| over valid joints and frames."""
    b, j, _, t = ref.shape
    valid = ((np.arange(j)[None, :] < cond["n_joints"][:, None])[:, :, None, None]
             & (np.arange(t)[None, :] < cond["motion_length"][:, None])[:, None, None, :])
    return float(np.abs(np.where(valid, ours - ref, 0)).max() / np.abs(np.where(valid, ref, 0)).max())


@pytest.mark.parametrize("fam", FAMILIES)
def test_forward_matches_official(families, fam):
    cfg, ema, raw, arrays = families[fam]
    assert cfg.family == fam
    cond = _cond(arrays)
    cond["edge_indexs"] = np.zeros((2, 2, 1), np.int64)   # an extra key, ignored
    model = OfficialModel(cfg, from_state_dict(ema, cfg.model), None, cfg.family)
    out = forward(model, arrays["x"], arrays["timesteps"], cond)
    assert out.shape == arrays["forward"].shape and out.dtype == np.float32
    assert _rel_error(out, arrays["forward"], cond) < 1e-4
    uncond = forward(model, arrays["x"], arrays["timesteps"], cond, force_mask=True)
    assert _rel_error(uncond, arrays["forward_force_mask"], cond) < 1e-4
    # The caption matters (so the test above could fail on a wrong null), and the raw weights
    # differ from the EMA (so the EMA selection is tested too).
    assert _rel_error(uncond, arrays["forward"], cond) > 1e-2
    raw_model = OfficialModel(cfg, from_state_dict(raw, cfg.model), None, cfg.family)
    out_raw = forward(raw_model, arrays["x"], arrays["timesteps"], cond)
    assert _rel_error(out_raw, arrays["forward_raw"], cond) < 1e-4
    assert _rel_error(out_raw, arrays["forward"], cond) > 1e-3


@pytest.mark.parametrize("fam", FAMILIES)
def test_key_inventory_is_the_checkpoints(families, fam):
    cfg, ema, _, _ = families[fam]
    want = state_dict_shapes(cfg.model)
    assert list(want) == list(ema)       # the official registration order, shared keys repeated
    assert all(want[k] == tuple(v.shape) for k, v in ema.items())


def test_state_dict_refusals(families):
    cfg, ema, _, _ = families["uniml3d_f60_v2"]
    key = "transformer_blocks.0.s_attn.graph_rel_scale"
    missing = {k: v for k, v in ema.items() if k != key}
    with pytest.raises(ParamsError, match=f"lacks {key}"):
        from_state_dict(missing, cfg.model)
    with pytest.raises(ParamsError, match="unexpected tensor extra.weight"):
        from_state_dict({**ema, "extra.weight": np.zeros(3)}, cfg.model)
    bad = dict(ema, **{"cond_embedder.weight": ema["cond_embedder.weight"][:, :-1]})
    with pytest.raises(ParamsError, match="cond_embedder.weight has shape"):
        from_state_dict(bad, cfg.model)
    shared = "transformer_blocks.0.s_attn.rope.spectral_encoder.rho.2.bias"
    with pytest.raises(ParamsError, match="differs"):
        from_state_dict(dict(ema, **{shared: ema[shared] + 1.0}), cfg.model)
    # Another family's state dict is refused by name, not misread.
    other = families["uniml3d_f60_v2_full_cross_attn"][1]
    with pytest.raises(ParamsError):
        from_state_dict(other, cfg.model)


def test_family_mapping_and_refusals():
    off = _official_json("uniml3d_f60_v2")
    assert "sampler_dataset_alpha" in off["dataset"]            # newer than the 0dd8855 schema
    assert family_name(off) == "uniml3d_f60_v2"
    del off["dataset"]["sampler_dataset_alpha"]
    assert family_name(off) == "uniml3d_f60_preview"
    bad = _official_json("mixamo_f60")
    bad["model"]["use_fancy_attention"] = True
    with pytest.raises(FamilyError, match="use_fancy_attention"):
        model_config(bad)
    for key, value in (("use_graph_emb", True), ("concat_parent_features", False),
                       ("cond_mode", "no_cond"), ("share_graph_attn_bias", True)):
        bad = _official_json("mixamo_f60")
        bad["model"][key] = value
        with pytest.raises(FamilyError, match=key):
            model_config(bad)


def test_released_configs_mirror_the_release():
    import importlib.util

    counts = {}
    for fam in FAMILIES:
        spec = importlib.util.spec_from_file_location(f"released_{fam}", CONFIGS / f"{fam}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        cfg = mod.get_config("bf16")
        assert cfg.family == fam and cfg.model.dtype == "bfloat16"
        shapes = state_dict_shapes(cfg.model)
        counts[fam] = sum(int(np.prod(s)) for k, s in shapes.items() if ".rope." not in k)
        m = cfg.model
        assert (m.ffn_dim, m.rope_base, m.d_e, m.max_hops) == (1365, 200.0, 128, 5)
    # The full released v2 model has 74.1 M parameters (issue 21); mixamo has 6 blocks.
    assert counts["uniml3d_f60_v2"] == counts["uniml3d_f60_preview"] == 74_077_328
    assert counts["mixamo_f60"] < counts["uniml3d_f60_v2_full_cross_attn"] < counts["uniml3d_f60_v2"]


def test_rotate_half_is_the_interleaved_rotation_reordered():
    """rotate_half pairs channel n with n + Dh/2 and turns by +theta: the interleaved rotation
    by -theta after moving channel pairs next to each other."""
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(3, 2, 5, 8)), jnp.float32)     # (B, H, L, Dh)
    ang = jnp.asarray(rng.normal(size=(3, 5, 4)), jnp.float32)
    perm = np.stack([np.arange(4), np.arange(4) + 4], -1).reshape(-1)   # (0, 4, 1, 5, ...)
    want = rotate(x[..., perm], -ang)[..., np.argsort(perm)]
    np.testing.assert_allclose(rotate_half(x, ang), want, atol=1e-6)
    np.testing.assert_allclose(rotate(x, ang, "half"), want, atol=1e-6)
    # Norm-preserving, and q.k depends only on the angle difference.
    np.testing.assert_allclose(jnp.linalg.norm(rotate_half(x, ang), axis=-1), jnp.linalg.norm(x, axis=-1), rtol=1e-5)
    q, k = x[0, 0, 0], x[1, 1, 1]
    dot = lambda a, b: float(jnp.dot(rotate_half(q[None, None], a[None])[0, 0], rotate_half(k[None, None], b[None])[0, 0]))
    a, b = ang[0, 0], ang[0, 1]
    assert abs(dot(a, b) - dot(a + 0.7, b + 0.7)) < 1e-5


def test_rotate_segments_rotates_each_block_on_its_own():
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.normal(size=(2, 3, 16)), jnp.float32)        # (H, L, Dh)
    a1 = jnp.asarray(rng.normal(size=(3, 4)), jnp.float32)
    a2 = jnp.asarray(rng.normal(size=(3, 4)), jnp.float32)
    out = rotate_segments(x, (a1, a2), "half")
    np.testing.assert_allclose(out[..., :8], rotate_half(x[..., :8], a1), atol=1e-6)
    np.testing.assert_allclose(out[..., 8:], rotate_half(x[..., 8:], a2), atol=1e-6)


def test_default_options_leave_old_fingerprints_unchanged():
    """A model file written before the options existed lacks their keys; its config hashes the
    same, and the model builds the same param tree from it."""
    from unimate_jax.model.config import model_config as paper_config
    from unimate_jax.model.fingerprint import shape_config
    from unimate_jax.model.options import OPTIONS, option

    m = paper_config()
    old = {k: v for k, v in m.to_dict().items() if k not in OPTIONS}
    assert shape_config(m) == shape_config(old)
    assert all(option(old, k) == OPTIONS[k][0] for k in OPTIONS)
    changed = paper_config(rope_pairing="half")
    assert shape_config(changed) != shape_config(m)
