"""TADiT: shapes, padding invariance, permutation equivariance, Spec-RoPE properties, AdaLN-Zero,
ablation switches, attention impls and input validation (tiny config)."""
from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from unimate_jax.errors import UnimateError
from unimate_jax.data import batch as batch_lib
from unimate_jax.model import config as config_lib
from unimate_jax.model.attention import attention
from unimate_jax.model.rope import LinearAngles, SignNetAngles, rotate
from unimate_jax.model.tadit import TADiT, init_params, param_shapes
from unimate_jax.model.toy import perturb_zero_params, toy_skeleton_batch
from unimate_jax.skeleton import Skeleton

ROOT = Path(__file__).resolve().parents[1]
# Tests run tiny shapes where compile time dominates: skip XLA's expensive CPU passes.
FAST = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


def fast_jit(fn, **kw):
    return jax.jit(fn, compiler_options=FAST if jax.default_backend() == "cpu" else None, **kw)
# Two trees with 5 and 7 joints (BFS order); the 7-joint one has siblings and a 3-deep chain.
PARENTS_5 = [0, 0, 0, 1, 2]
PARENTS_7 = [0, 0, 0, 1, 1, 2, 5]


def load_tiny(variant: str = ""):
    spec = importlib.util.spec_from_file_location("tiny_config", ROOT / "configs/tiny.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.get_config(variant)


@pytest.fixture(scope="session")
def cfg():
    return load_tiny()


@pytest.fixture(scope="session")
def model(cfg):
    return TADiT(cfg.model)


@pytest.fixture(scope="session")
def params0(model):
    return init_params(model, jax.random.key(0))


@pytest.fixture(scope="session")
def params(params0):
    return perturb_zero_params(params0)


@pytest.fixture(scope="session")
def apply(model):
    return fast_jit(model.apply)


def make_inputs(cfg, parents_list=(PARENTS_5, PARENTS_7), bucket=8, frames=6, valid_frames=None,
                seed=0, pad_noise=True):
    """Inputs with garbage in every padded slot (the model must ignore it)."""
    rng = np.random.default_rng(seed)
    b = len(parents_list)
    skel = toy_skeleton_batch(parents_list, bucket, cfg.model, seed=seed)
    text = rng.normal(size=(b, 3, cfg.model.text_dim)).astype(np.float32)
    x = rng.normal(size=(b, frames, bucket, 12)).astype(np.float32)
    if not pad_noise:
        x *= skel.joint_mask[:, None, :, None]
    frame_mask = np.zeros((b, frames), bool)
    frame_mask[:, : (valid_frames or frames)] = True
    tau = np.array([0.3, 0.8][:b], np.float32)
    text_mask = np.array([[True, True, False], [True, True, True]][:b])
    return dict(x=x, tau=tau, skel=skel, text=text, text_mask=text_mask, frame_mask=frame_mask,
                drop=np.zeros((b,), bool))


def run(apply, params, inp, **kw):
    return np.asarray(apply({"params": params}, inp["x"], inp["tau"], inp["skel"], inp["text"],
                            inp["text_mask"], inp["frame_mask"], inp["drop"], **kw))


def test_shapes_and_zero_output_at_init(cfg, apply, params0, params):
    inp = make_inputs(cfg)
    out0 = run(apply, params0, inp)
    assert out0.shape == (2, 6, 8, 12) and out0.dtype == np.float32
    np.testing.assert_array_equal(out0, 0.0)  # zero-init decoders (DiT)
    out = run(apply, params, inp)
    assert np.all(np.isfinite(out)) and np.std(out[0, :, :5]) > 1e-2
    np.testing.assert_array_equal(out[0, :, 5:], 0.0)  # padded joints of the 5-joint skeleton


def test_adaln_zero_block_is_identity_at_init(cfg):
    from unimate_jax.model.blocks import TADiTBlock

    b, f, j, d = 1, 3, 5, cfg.model.d_model
    rng = np.random.default_rng(1)
    z = jnp.asarray(rng.normal(size=(b, f, j, d)), jnp.float32)
    c = jnp.asarray(rng.normal(size=(b, d)), jnp.float32)
    skel = toy_skeleton_batch([PARENTS_5], j, cfg.model)
    angles = jnp.asarray(rng.normal(size=(b, j, d // cfg.model.num_heads // 2)), jnp.float32)
    tangles = jnp.zeros((f, d // cfg.model.num_heads // 2))
    block = TADiTBlock(load_tiny("cross_attention").model)
    args = (z, c, angles, tangles, skel.hops, skel.relations, skel.joint_mask, np.ones((b, f), bool),
            jnp.ones((b, 2, d)), np.ones((b, 2), bool))

    @fast_jit
    def init_apply(key):
        variables = block.init(key, *args)
        return variables, block.apply(variables, *args)

    variables, out = init_apply(jax.random.key(0))
    np.testing.assert_array_equal(np.asarray(out), np.asarray(z))
    # ... and not the identity once the gates open (the sublayers do something).
    opened = perturb_zero_params(variables["params"])
    out2 = fast_jit(block.apply)({"params": opened}, *args)
    assert float(jnp.abs(out2 - z).max()) > 1e-2


def test_padded_joints_and_frames_change_nothing(cfg, apply, params):
    small = make_inputs(cfg, bucket=8, frames=6)
    out = run(apply, params, small)
    big = make_inputs(cfg, bucket=16, frames=9, valid_frames=6)
    big["x"][:, :6, :8] = np.where(small["skel"].joint_mask[:, None, :, None], small["x"], big["x"][:, :6, :8])
    out_big = run(apply, params, big)
    for i, n in enumerate((5, 7)):
        np.testing.assert_allclose(out_big[i, :6, :n], out[i, :, :n], atol=1e-5, rtol=1e-5)
    np.testing.assert_array_equal(out_big[:, 6:], 0.0)
    np.testing.assert_array_equal(out_big[0, :, 5:], 0.0)


def _permute(inp, perm):
    """Relabels joints of every batch row by `perm` (new index -> old index)."""
    s = inp["skel"]
    fields = {}
    for name in ("rest_positions", "parent_rest_positions", "depths", "name_emb", "eigvecs",
                 "joint_mask", "root_mask"):
        fields[name] = getattr(s, name)[:, perm]
    fields["relations"] = s.relations[:, perm][:, :, perm]
    fields["hops"] = s.hops[:, perm][:, :, perm]
    out = dict(inp)
    out["skel"] = batch_lib.SkeletonBatch(**fields)
    out["x"] = inp["x"][:, :, perm]
    return out


@pytest.mark.parametrize("variant", ["", "linear_rope"])
def test_permutation_equivariance(cfg, apply, params, model, variant):
    if variant:
        c = load_tiny(variant)
        m = TADiT(c.model)
        p, fn = perturb_zero_params(init_params(m, jax.random.key(1))), fast_jit(m.apply)
    else:
        p, fn = params, apply
    inp = make_inputs(cfg, parents_list=(PARENTS_7, PARENTS_7), pad_noise=False)
    # Relabel the non-root joints (and move the root too: it is found by root_mask, not index 0).
    perm = np.array([3, 6, 0, 1, 5, 2, 4, 7])
    out = run(fn, p, inp)
    out_p = run(fn, p, _permute(inp, perm))
    np.testing.assert_allclose(out_p, out[:, :, perm], atol=1e-5, rtol=1e-4)
    assert np.abs(out - out[:, :, ::-1]).max() > 1e-2  # outputs are not trivially joint-constant


def test_topology_inputs_reach_the_output(cfg, apply, params):
    """Graph bias, Spec-RoPE, depths, names and rest positions are all wired in."""
    inp = make_inputs(cfg)
    base = run(apply, params, inp)
    s = inp["skel"]
    edits = {
        "relations": s.replace(relations=np.where(s.relations == 2, 3, s.relations)),
        "hops": s.replace(hops=np.minimum(s.hops * 2, cfg.model.max_hops)),
        "eigvecs": s.replace(eigvecs=s.eigvecs[..., ::-1].copy()),
        "depths": s.replace(depths=np.minimum(s.depths + 1, cfg.model.max_depth)),
        "name_emb": s.replace(name_emb=s.name_emb[:, ::-1].copy()),
        "rest_positions": s.replace(rest_positions=s.rest_positions * 2),
    }
    for name, skel in edits.items():
        out = run(apply, params, dict(inp, skel=skel))
        assert np.abs(out - base).max() > 1e-4, f"{name} does not influence the output"
    dropped = run(apply, params, dict(inp, drop=np.ones(2, bool)))
    other_text = run(apply, params, dict(inp, text=inp["text"] * -1.0, drop=np.ones(2, bool)))
    np.testing.assert_allclose(dropped, other_text, atol=1e-6)  # null embedding ignores text
    assert np.abs(dropped - base).max() > 1e-4


def test_spec_rope_linear_is_relative_prop1():
    m, hd = 8, 16
    rng = np.random.default_rng(0)
    mod = LinearAngles(hd)
    s = jnp.asarray(rng.normal(size=(4, m)), jnp.float32)
    w = mod.init(jax.random.key(0), s)
    angles = lambda x: mod.apply(w, x)
    q = jnp.asarray(rng.normal(size=(1, 4, hd)), jnp.float32)  # (H, L, Dh), heads-major
    k = jnp.asarray(rng.normal(size=(1, 4, hd)), jnp.float32)
    dots = jnp.einsum("hid,hjd->ij", rotate(q, angles(s)), rotate(k, angles(s)))
    shift = jnp.asarray(rng.normal(size=(1, m)) * 3.0, jnp.float32)
    dots_shifted = jnp.einsum("hid,hjd->ij", rotate(q, angles(s + shift)), rotate(k, angles(s + shift)))
    np.testing.assert_allclose(dots_shifted, dots, atol=1e-4)
    # <R(s_i) q, R(s_j) k> = q^T R(s_j - s_i) k, i.e. <q, R(s_j - s_i) k> for the transposed form.
    i, j = 1, 3
    rel = rotate(k[:, j][:, None], angles(s[j] - s[i])[None])
    np.testing.assert_allclose(float(jnp.sum(q[:, i] * rel[:, 0])), float(dots[i, j]), atol=1e-4)
    assert float(jnp.abs(dots - jnp.einsum("hid,hjd->ij", q, k)).max()) > 1e-2  # rotation acts


def test_rotate_is_the_appendix_pair_rotation():
    # channel pair (2n, 2n+1) times [[cos, sin], [-sin, cos]], written out per pair
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2, 3, 5, 8)).astype(np.float32)       # (B, H, L, Dh)
    ang = rng.normal(size=(2, 5, 4)).astype(np.float32)        # (B, L, Dh/2), shared by heads
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    want = np.empty_like(x)
    want[..., 0::2] = c * x[..., 0::2] + s * x[..., 1::2]
    want[..., 1::2] = -s * x[..., 0::2] + c * x[..., 1::2]
    np.testing.assert_allclose(np.asarray(rotate(jnp.asarray(x), jnp.asarray(ang))), want, atol=1e-6)


def test_signnet_is_sign_invariant():
    rng = np.random.default_rng(0)
    u = jnp.asarray(rng.normal(size=(2, 6, 8)), jnp.float32)
    mod = SignNetAngles(16, hidden=8)
    w = mod.init(jax.random.key(0), u)
    base = mod.apply(w, u)
    assert base.shape == (2, 6, 8)
    for cols in ([0], [3, 5], list(range(8))):
        flip = np.ones(8, np.float32)
        flip[cols] = -1.0
        np.testing.assert_allclose(mod.apply(w, u * flip), base, atol=1e-6)
    assert float(jnp.abs(mod.apply(w, u * 1.5) - base).max()) > 1e-3  # but not constant


def test_path_graph_first_eigenvector_is_monotone_prop3():
    for j in (5, 12, 33):
        skel = Skeleton(np.maximum(np.arange(j) - 1, 0), np.ones((j, 3)), [str(i) for i in range(j)])
        u1 = skel.laplacian_eigenvectors(4)[0][:, 0]
        d = np.diff(u1)
        assert np.all(d > 0) or np.all(d < 0)
        # closed form u_1(j) ~ cos((j + 1/2) pi / J)
        ref = np.cos((np.arange(j) + 0.5) * np.pi / j)
        assert abs(abs(np.dot(u1, ref / np.linalg.norm(ref))) - 1.0) < 1e-5


def _keys(tree, prefix=""):
    out = set()
    for k, v in tree.items():
        out.add(prefix + k)
        if isinstance(v, dict):
            out |= _keys(v, prefix + k + "/")
    return out


def _count(tree):
    return sum(int(np.prod(x.shape)) for x in jax.tree.leaves(tree))


def test_ablation_switches_remove_their_params():
    trees = {v: param_shapes(TADiT(load_tiny(v).model)) for v in
             ("", "no_graph_bias", "no_spec_rope", "linear_rope", "no_topo", "no_names", "cross_attention")}
    keys = {v: _keys(t) for v, t in trees.items()}
    full = keys[""]
    assert any("graph_bias" in k for k in full) and "spec_rope" in full and "topo" in full
    assert "E_name" in full and not any("text_attn" in k for k in full)
    assert not any("graph_bias" in k for k in keys["no_graph_bias"])
    assert not any("spec_rope" in k for k in keys["no_spec_rope"])
    assert {k for k in keys["linear_rope"] if k.startswith("spec_rope")} == {"spec_rope", "spec_rope/omega"}
    assert not any(k.startswith("topo") for k in keys["no_topo"])
    assert "E_name" not in keys["no_names"]
    assert any("text_attn" in k for k in keys["cross_attention"])
    for v in ("no_graph_bias", "no_spec_rope", "no_topo", "no_names"):
        assert keys[v] < full and _count(trees[v]) < _count(trees[""]), v
    assert _count(trees["cross_attention"]) > _count(trees[""])


def test_attention_impls_agree():
    rng = np.random.default_rng(0)
    q, k, v = (jnp.asarray(rng.normal(size=(2, 3, 2, 5, 8)), jnp.float32) for _ in range(3))  # (B, F, H, L, Dh)
    bias = jnp.asarray(rng.normal(size=(2, 1, 2, 5, 5)), jnp.float32)
    mask = jnp.asarray(np.array([1, 1, 1, 0, 1], bool))[None, None, None, None, :]
    a = attention(q, k, v, bias, mask, impl="xla")
    b = attention(q, k, v, bias, mask, impl="fused")
    np.testing.assert_allclose(a, b, atol=1e-5)
    # the textbook formula, softmax(q k^T / sqrt(d) + bias) v over the allowed keys only
    logits = np.einsum("...hqd,...hkd->...hqk", q, k) / np.sqrt(8) + np.asarray(bias)
    logits = np.where(np.asarray(mask), logits, -np.inf)
    w = np.exp(logits - logits.max(-1, keepdims=True))
    ref = np.einsum("...hqk,...hkd->...hqd", w / w.sum(-1, keepdims=True), v)
    np.testing.assert_allclose(a, ref, atol=1e-5)
    # masked key really has no influence
    v2 = v.at[..., 3, :].set(100.0)
    np.testing.assert_allclose(attention(q, k, v2, bias, mask), a, atol=1e-5)
    # a fully masked row: uniform weights over the keys, not NaN
    out = attention(q, k, v, None, jnp.zeros((5,), bool))
    np.testing.assert_allclose(out, np.broadcast_to(np.asarray(v).mean(-2, keepdims=True), out.shape), atol=1e-5)


def test_fused_and_bf16_models_match_reference(cfg, apply, params):
    inp = make_inputs(cfg)
    ref = run(apply, params, inp)
    fused = TADiT(load_tiny("fused").model)
    np.testing.assert_allclose(run(fast_jit(fused.apply), params, inp), ref, atol=1e-4, rtol=1e-4)
    bf16 = TADiT(load_tiny("bf16").model)
    out = run(fast_jit(bf16.apply), params, inp)
    assert out.dtype == np.float32
    assert np.abs(out - ref).max() < 0.05 * np.abs(ref).max()


def test_bf16_dense_is_a_bf16_dot_with_float32_output():
    """The form oneDNN runs on AMX (and GPUs run as mixed precision); a bf16-output dot is the
    slow path on CPU (benchmarks/bench_sampling.py: the paper config's forward 2.2x faster)."""
    from unimate_jax.model.layers import dense

    layer = dense(16, ("embed", "mlp"), name="d", dtype=jnp.bfloat16)
    x = jnp.ones((4, 8), jnp.float32)
    variables = layer.init(jax.random.key(0), x)
    hlo = jax.jit(layer.apply).lower(variables, x).as_text()
    dots = [line for line in hlo.splitlines() if "dot_general" in line]
    assert len(dots) == 1 and "bf16" in dots[0].split("dot_general")[1] and "-> tensor<4x16xf32>" in dots[0]
    assert layer.apply(variables, x).dtype == jnp.bfloat16


def test_return_attention_sows_maps(cfg, model, params):
    inp = make_inputs(cfg)
    out, state = fast_jit(lambda p: model.apply(
        {"params": p}, inp["x"], inp["tau"], inp["skel"], inp["text"], inp["text_mask"],
        inp["frame_mask"], inp["drop"], return_attention=True, mutable=["intermediates"]))(params)
    maps = state["intermediates"]["block_0"]["joint"]["joint_attn"]["attention"][0]
    assert maps.shape == (2, 7, 2, 8, 8)                   # (B, T+1, H, J, J)
    np.testing.assert_allclose(maps.sum(-1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(maps[0, ..., 5:], 0.0)   # padded keys get no weight
    assert "topo_attention" in state["intermediates"]["topo"]


def test_bad_inputs_raise_clear_errors(cfg):
    # multiples of 8 up to 64, then of 16: a 41-joint rig runs at 48, not 64
    assert [batch_lib.joint_bucket(n) for n in (5, 41, 61, 65, 113)] == [8, 48, 64, 80, 128]
    assert batch_lib.joint_bucket(5, cfg.model.joint_buckets) == 8
    with pytest.raises(batch_lib.BatchError, match="200 joints.*largest joint bucket 128"):
        batch_lib.joint_bucket(200)
    with pytest.raises(batch_lib.BatchError, match="7 joints, more than the joint bucket 5"):
        toy_skeleton_batch([PARENTS_7], 5, cfg.model)
    skel = toy_skeleton_batch([PARENTS_5], 8, cfg.model)
    batch_lib.validate(skel, cfg)
    bad = skel.replace(eigvecs=skel.eigvecs[..., :3])
    with pytest.raises(batch_lib.BatchError, match=r"skeleton.eigvecs: expected shape \(1, 8, 8\), found \(1, 8, 3\)"):
        batch_lib.validate(bad, cfg)
    with pytest.raises(batch_lib.BatchError, match="skeleton.relations: expected a int array, found dtype float32"):
        batch_lib.validate(skel.replace(relations=skel.relations.astype(np.float32)), cfg)
    motion = batch_lib.MotionBatch(x1=np.zeros((1, 4, 8, 11), np.float32), frame_mask=np.ones((1, 4), bool),
                                   text_tokens=np.zeros((1, 2, 16), np.float32), text_mask=np.ones((1, 2), bool))
    with pytest.raises(batch_lib.BatchError, match=r"motion.x1: expected shape \(1, 4, 8, 12\)"):
        batch_lib.validate(batch_lib.Batch(skeleton=skel, motion=motion), cfg)
    with pytest.raises(config_lib.ConfigError, match="unknown config variant 'no_such'.*valid: .*bf16"):
        load_tiny("bf16,no_such")
    assert issubclass(batch_lib.BatchError, UnimateError) and issubclass(config_lib.ConfigError, UnimateError)


def test_config_variants(cfg):
    paper = config_lib.apply_variants(config_lib.base_config(), "")
    m = paper.model
    assert (m.num_blocks, m.d_model, m.num_heads, m.ffn_dim, m.d_e, m.m, m.n_q) == (8, 512, 8, 2048, 128, 8, 4)
    assert (paper.flow.lambda_geo, paper.flow.lambda_smooth, paper.flow.p_uncond) == (0.5, 0.1, 0.1)
    assert (paper.sampling.num_steps, paper.sampling.cfg_scale) == (50, 3.0)
    c = load_tiny("no_topo,linear_rope,frames=180,bf16,cross_attention")
    assert (c.model.use_topo_conditioner, c.model.spec_rope_backend, c.model.num_frames,
            c.model.dtype, c.model.text_conditioning) == (False, "linear", 180, "bfloat16", "cross_attention")
    with pytest.raises(config_lib.ConfigError, match="frames=N needs an integer"):
        load_tiny("frames=abc")


# The released checkpoints' architecture options (model/options.py), on the tiny widths.
RELEASE = dict(rope_pairing="half", swiglu_bias=True, norm_weights=True, adaln_act="silu",
               signnet_activation="gelu", signnet_rho_hidden=8, graph_bias_style="scaled",
               num_relations=6, max_hops=5, time_freq_dim=32, time_scale=1.0, text_null="zero",
               topo_style="pma", root_embedders=True, embed_skeleton_row=True, head_style="shared",
               zero_padded_outputs=False)
FULL = dict(RELEASE, attention_layout="full", use_graph_bias=False, text_conditioning="cross_attention",
            text_null="learned_raw", text_adaln=False, text_attn_gated=False)


@pytest.fixture(scope="session", params=["factored", "full"])
def release(request, cfg):
    mc = cfg.model.copy_and_resolve_references()
    mc.update(RELEASE if request.param == "factored" else FULL)
    config_lib.validate_model_config(mc)
    m = TADiT(mc)
    return mc, perturb_zero_params(init_params(m, jax.random.key(2))), fast_jit(m.apply)


def test_release_options_keep_the_model_properties(release):
    """Padding, joint relabelling (root moved too) and CFG behave as in the paper model."""
    mc, p, fn = release
    small = make_inputs(SimpleNamespace(model=mc), bucket=8, frames=6)
    out = run(fn, p, small)
    assert np.all(np.isfinite(out))
    # Padded outputs are left as computed (zero_padded_outputs=False) ...
    assert np.abs(out[0, :, 5:]).max() > 1e-3
    # ... and padded joints and frames change nothing on the valid ones.
    big = make_inputs(SimpleNamespace(model=mc), bucket=16, frames=9, valid_frames=6)
    big["x"][:, :6, :8] = np.where(small["skel"].joint_mask[:, None, :, None], small["x"], big["x"][:, :6, :8])
    out_big = run(fn, p, big)
    for i, n in enumerate((5, 7)):
        np.testing.assert_allclose(out_big[i, :6, :n], out[i, :, :n], atol=1e-5, rtol=1e-4)
    inp = make_inputs(SimpleNamespace(model=mc), parents_list=(PARENTS_7, PARENTS_7), pad_noise=False)
    perm = np.array([3, 6, 0, 1, 5, 2, 4, 7])
    base = run(fn, p, inp)
    np.testing.assert_allclose(run(fn, p, _permute(inp, perm))[:, :, :7], base[:, :, perm][:, :, :7],
                               atol=1e-5, rtol=1e-4)
    # The null text ignores the prompt and differs from the prompted output.
    dropped = run(fn, p, dict(inp, drop=np.ones(2, bool)))
    np.testing.assert_allclose(dropped, run(fn, p, dict(inp, text=-inp["text"], drop=np.ones(2, bool))), atol=1e-6)
    assert np.abs(dropped - base).max() > 1e-4


def test_release_options_have_their_params(release):
    mc, p, _ = release
    keys = set(_keys(p))
    for k in ("mlp_root_rest/fc1/kernel", "mlp_root_motion/fc1/kernel", "topo/swiglu/w1/bias",
              "root_norm_q/scale", "head_adaln/W_c/kernel", "block_0/ffn/norm/scale", "block_0/swiglu/w2/bias"):
        assert k in keys, k
    assert "root_adaln/W_c/kernel" not in keys and "text/null" not in keys
    if mc.attention_layout == "full":
        assert "block_0/full/full_attn/query/kernel" in keys and "block_0/temporal/norm/scale" not in keys
        assert "text/null_raw" in keys and "block_0/text/adaln/W_c/kernel" not in keys
        assert p["spec_rope"]["ang_out"]["kernel"].shape[-1] == mc.d_model // mc.num_heads // 4
    else:
        assert p["block_0"]["graph_bias"]["E_d"].shape[0] == 6 and "block_0/graph_bias/s_r" in keys
