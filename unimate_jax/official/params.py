"""Official state dicts <-> our Flax params, for the released families.

`state_dict_shapes(model_cfg)` is the official key inventory of a family (in the official
modules' registration order, shared modules listed under every path that holds them, as
`state_dict()` writes them); `from_state_dict(tensors, model_cfg)` checks a state dict against it
and builds our param tree. torch Linear weights are (out, in), our kernels (in, out); fused
official projections (qkv, w12, kv, the 9- or 6-chunk AdaLN) are split into our per-part
kernels, and each AdaLN chunk triple (shift, scale, gate) becomes our (alpha=gate, beta=shift,
gamma=scale) order.
"""
from __future__ import annotations

from collections import OrderedDict

import jax
import numpy as np

from unimate_jax.errors import UnimateError
from unimate_jax.model.options import option
from unimate_jax.model.tadit import TADiT, param_shapes


class ParamsError(UnimateError, ValueError):
    """A state dict that is not the family's: a missing, unexpected or misshapen tensor."""


def _dims(mc):
    d, h = mc.d_model, mc.num_heads
    return d, h, d // h


def _full(mc) -> bool:
    return option(mc, "attention_layout") == "full"


def _check_release(mc) -> None:
    if option(mc, "head_style") != "shared" or (mc.use_topo_conditioner and option(mc, "topo_style") != "pma"):
        raise ParamsError("model config is not a released family (see unimate_jax.official.family)")


def _linear(out: int, inp: int, bias: bool = True):
    return [("weight", (out, inp))] + ([("bias", (out,))] if bias else [])


def _mlp2(d_in: int, hidden: int, d_out: int):
    return [(f"0.{k}", s) for k, s in _linear(hidden, d_in)] + [(f"2.{k}", s) for k, s in _linear(d_out, hidden)]


def _spectral(mc, out_dim: int):
    if mc.spec_rope_backend == "linear":
        return [("frequencies", (out_dim, mc.m))]
    hid, rho = mc.signnet_hidden, option(mc, "signnet_rho_hidden") or 2 * mc.signnet_hidden
    return ([(f"phi.{k}", s) for k, s in _mlp2(1, hid, hid)]
            + [("rho.0.weight", (rho, mc.m * hid)), ("rho.0.bias", (rho,)),
               ("rho.2.weight", (out_dim, rho)), ("rho.2.bias", (out_dim,))])


def _mha(d: int):
    return [("in_proj_weight", (3 * d, d)), ("in_proj_bias", (3 * d,)),
            ("out_proj.weight", (d, d)), ("out_proj.bias", (d,))]


def _swiglu(d: int, hidden: int):
    return [(f"w12.{k}", s) for k, s in _linear(2 * hidden, d)] + [(f"w3.{k}", s) for k, s in _linear(d, hidden)]


def _self_attn(d: int, hd: int):
    return ([(f"qkv.{k}", s) for k, s in _linear(3 * d, d)] + [(f"proj.{k}", s) for k, s in _linear(d, d)]
            + [("q_norm.weight", (hd,)), ("k_norm.weight", (hd,))])


def state_dict_shapes(mc) -> "OrderedDict[str, tuple]":
    """The official `state_dict()` keys and shapes of the released model `mc` describes."""
    _check_release(mc)
    d, h, hd = _dims(mc)
    full, cross = _full(mc), mc.text_conditioning == "cross_attention"
    rope_out = hd // 4 if full else hd // 2
    out: OrderedDict[str, tuple] = OrderedDict()

    def add(prefix, items):
        for k, s in items:
            out[f"{prefix}.{k}" if prefix else k] = tuple(int(v) for v in s)

    if cross:
        add("", [("null_caption", (1, 1, mc.text_dim))])
    add("cond_embedder", _linear(d, mc.text_dim))
    add("time_embedder.mlp", _mlp2(option(mc, "time_freq_dim") or d, d, d))
    f = mc.feature_dim
    for name in ("root_tpos_embedder", "root_x_embedder", "joint_tpos_embedder", "parent_tpos_embedder"):
        add(f"input_layer.{name}", _mlp2(f, d, d))
    add("input_layer.tpos_fuse", _mlp2(2 * d, d, d))
    add("input_layer.joint_x_embedder", _mlp2(f, d, d))
    if mc.use_topo_conditioner:
        add("tpos_pool.pool", [("queries", (1, mc.n_q, d)), ("norm_q.weight", (d,)), ("norm_kv.weight", (d,))])
        add("tpos_pool.pool.cross_attn", _mha(d))
        add("tpos_pool.pool", [("norm_ff.weight", (d,))])
        add("tpos_pool.pool.ffn", _swiglu(d, 2 * d))
        add("tpos_pool.pool", [("norm_out.weight", (d,))] + [(f"out_proj.{k}", s) for k, s in _linear(d, d)])
    if mc.use_name_embedding:
        add("joint_name_embedder", _linear(d, mc.name_dim))
    add("depth_embedding", [("weight", (mc.max_depth + 1, d))])
    rope_root = "rope" if full else "rope_j"
    add(f"{rope_root}.spectral_encoder", _spectral(mc, rope_out))
    for i in range(mc.num_blocks):
        p = f"transformer_blocks.{i}"
        if full:
            add(p, [("norm1.weight", (d,))])
            add(f"{p}.attn.rope.spectral_encoder", _spectral(mc, rope_out))
            add(f"{p}.attn", _self_attn(d, hd))
            add(p, [("norm_c.weight", (d,))])
            add(f"{p}.c_attn", [(f"q_proj.{k}", s) for k, s in _linear(d, d)]
                + [(f"kv_proj.{k}", s) for k, s in _linear(2 * d, d)]
                + [(f"proj.{k}", s) for k, s in _linear(d, d)]
                + [("q_norm.weight", (hd,)), ("k_norm.weight", (hd,))])
            add(p, [("norm2.weight", (d,))])
            chunks = 6
        else:
            add(p, [("norm_s.weight", (d,))])
            if mc.use_graph_bias:
                add(f"{p}.s_attn", [("graph_dist_scale", (1,)), ("graph_rel_scale", (1,))])
            add(f"{p}.s_attn.rope.spectral_encoder", _spectral(mc, rope_out))
            add(f"{p}.s_attn", _self_attn(d, hd))
            if mc.use_graph_bias:
                add(f"{p}.s_attn", [("graph_dist_embedding.weight", (mc.max_hops + 1, mc.d_e))]
                    + [(f"graph_dist_proj.{k}", s) for k, s in _linear(h, mc.d_e)]
                    + [("graph_rel_embedding.weight", (option(mc, "num_relations"), mc.d_e))]
                    + [(f"graph_rel_proj.{k}", s) for k, s in _linear(h, mc.d_e)])
            add(p, [("norm_t.weight", (d,))])
            add(f"{p}.t_attn", _self_attn(d, hd))
            add(p, [("norm_mlp.weight", (d,))])
            chunks = 9
        add(f"{p}.mlp", _swiglu(d, mc.ffn_dim))
        add(f"{p}.adaLN_modulation.1", _linear(chunks * d, d))
    add("final_layer", [("norm_final.weight", (d,))])
    add("final_layer.root_cross_attn", _mha(d))
    add("final_layer", [("root_cross_norm_q.weight", (d,)), ("root_cross_norm_kv.weight", (d,))])
    add("final_layer.root_out", _mlp2(d, d, f))
    add("final_layer.joint_out", _mlp2(d, d, f))
    add("final_layer.adaLN_modulation.1", _linear(2 * d, d))
    return out


def check_state_dict(tensors: dict, mc) -> None:
    """Raises ParamsError naming the first missing, unexpected or misshapen key."""
    want = state_dict_shapes(mc)
    for key in want:
        if key not in tensors:
            raise ParamsError(f"state dict lacks {key} (expected shape {want[key]})")
    for key in tensors:
        if key not in want:
            raise ParamsError(f"unexpected tensor {key} in the state dict")
    for key, shape in want.items():
        got = tuple(np.shape(tensors[key]))
        if got != shape:
            raise ParamsError(f"tensor {key} has shape {got}, expected {shape}")


def from_state_dict(tensors: dict, mc) -> dict:
    """An official state dict (name -> array, float) -> our Flax param tree for `mc`."""
    check_state_dict(tensors, mc)
    d, h, hd = _dims(mc)
    full, cross = _full(mc), mc.text_conditioning == "cross_attention"
    t = {k: np.asarray(v, np.float32) for k, v in tensors.items()}

    def lin(p):
        return {"kernel": t[f"{p}.weight"].T, "bias": t[f"{p}.bias"]}

    def mlp2(p):
        return {"fc1": lin(f"{p}.0"), "fc2": lin(f"{p}.2")}

    def norm(p):
        return {"scale": t[f"{p}.weight"]}

    def heads_in(w, b, heads):       # (heads*hd_, d_in) torch -> (d_in, heads, hd_) kernel
        return {"kernel": w.T.reshape(w.shape[1], heads, -1), "bias": b.reshape(heads, -1)}

    def heads_out(w, b, heads):      # (d_out, heads*hd_) -> (heads, hd_, d_out)
        return {"kernel": w.T.reshape(heads, -1, w.shape[0]), "bias": b}

    def split_in(w, b, n, heads):
        rows = w.shape[0] // n
        return [heads_in(w[i * rows:(i + 1) * rows], b[i * rows:(i + 1) * rows], heads) for i in range(n)]

    def self_attn(p):
        q, k, v = split_in(t[f"{p}.qkv.weight"], t[f"{p}.qkv.bias"], 3, h)
        return {"query": q, "key": k, "value": v,
                "out": heads_out(t[f"{p}.proj.weight"], t[f"{p}.proj.bias"], h),
                "q_norm": norm(f"{p}.q_norm"), "k_norm": norm(f"{p}.k_norm")}

    def mha(p, heads):  # nn.MultiheadAttention (no QK-norm)
        q, k, v = split_in(t[f"{p}.in_proj_weight"], t[f"{p}.in_proj_bias"], 3, heads)
        return {"query": q, "key": k, "value": v,
                "out": heads_out(t[f"{p}.out_proj.weight"], t[f"{p}.out_proj.bias"], heads)}

    def swiglu(p):
        w, b = t[f"{p}.w12.weight"], t[f"{p}.w12.bias"]
        n = w.shape[0] // 2   # first half goes through SiLU, second half is the linear gate
        return {"w1": {"kernel": w[:n].T, "bias": b[:n]}, "w3": {"kernel": w[n:].T, "bias": b[n:]},
                "w2": lin(f"{p}.w3")}

    def adaln(p, n_sub):
        w, b = t[f"{p}.weight"], t[f"{p}.bias"]
        out = []
        for s in range(n_sub):        # official chunks per sublayer: shift, scale, gate
            sl = lambda c: slice((3 * s + c) * d, (3 * s + c + 1) * d)
            order = (2, 0, 1)         # ours: alpha (gate), beta (shift), gamma (scale)
            out.append({"adaln": {"W_c": {"kernel": np.stack([w[sl(c)].T for c in order], axis=1),
                                "bias": np.stack([b[sl(c)] for c in order], axis=0)}}})
        return out

    def spectral(p):
        if mc.spec_rope_backend == "linear":
            return {"omega": t[f"{p}.frequencies"].T}
        return {"sym_in": lin(f"{p}.phi.0"), "sym_out": lin(f"{p}.phi.2"),
                "ang_in": lin(f"{p}.rho.0"), "ang_out": lin(f"{p}.rho.2")}

    il = "input_layer"
    params = {
        "text": {"proj": lin("cond_embedder")},
        "t_embed": {"mlp": mlp2("time_embedder.mlp")},
        "mlp_root_rest": mlp2(f"{il}.root_tpos_embedder"),
        "mlp_root_motion": mlp2(f"{il}.root_x_embedder"),
        "mlp_jt": mlp2(f"{il}.joint_tpos_embedder"),
        "mlp_pa": mlp2(f"{il}.parent_tpos_embedder"),
        "mlp_fuse": mlp2(f"{il}.tpos_fuse"),
        "mlp_motion": mlp2(f"{il}.joint_x_embedder"),
        "E_depth": {"embedding": t["depth_embedding.weight"]},
    }
    if cross:
        params["text"]["null_raw"] = t["null_caption"].reshape(-1)
    if mc.use_topo_conditioner:
        pp = "tpos_pool.pool"
        params["topo"] = {
            "queries": t[f"{pp}.queries"][0], "norm_q": norm(f"{pp}.norm_q"), "norm_kv": norm(f"{pp}.norm_kv"),
            "attn": mha(f"{pp}.cross_attn", 4), "norm_ff": norm(f"{pp}.norm_ff"),
            "swiglu": swiglu(f"{pp}.ffn"), "norm_out": norm(f"{pp}.norm_out"), "out": lin(f"{pp}.out_proj")}
    if mc.use_name_embedding:
        params["E_name"] = lin("joint_name_embedder")
    rope_root = "rope" if full else "rope_j"
    params["spec_rope"] = spectral(f"{rope_root}.spectral_encoder")
    shared = [k for k in t if k.startswith(f"{rope_root}.spectral_encoder.")]
    for i in range(mc.num_blocks):
        p = f"transformer_blocks.{i}"
        copy = f"{p}.attn.rope" if full else f"{p}.s_attn.rope"
        for k in shared:  # the one shared module, repeated under every block in state_dict()
            if not np.array_equal(t[k], t[copy + k[len(rope_root):]]):
                raise ParamsError(f"tensor {copy + k[len(rope_root):]} differs from {k}, which "
                                  "the official model shares with every block")
        blk = {"swiglu": swiglu(f"{p}.mlp")}
        if full:
            a_full, a_ffn = adaln(f"{p}.adaLN_modulation.1", 2)
            kv = split_in(t[f"{p}.c_attn.kv_proj.weight"], t[f"{p}.c_attn.kv_proj.bias"], 2, h)
            blk["full"] = dict(a_full, norm=norm(f"{p}.norm1"), full_attn=self_attn(f"{p}.attn"))
            blk["text"] = {"norm": norm(f"{p}.norm_c"), "text_attn": {
                "query": heads_in(t[f"{p}.c_attn.q_proj.weight"], t[f"{p}.c_attn.q_proj.bias"], h),
                "key": kv[0], "value": kv[1],
                "out": heads_out(t[f"{p}.c_attn.proj.weight"], t[f"{p}.c_attn.proj.bias"], h),
                "q_norm": norm(f"{p}.c_attn.q_norm"), "k_norm": norm(f"{p}.c_attn.k_norm")}}
            blk["ffn"] = dict(a_ffn, norm=norm(f"{p}.norm2"))
        else:
            a_s, a_t, a_m = adaln(f"{p}.adaLN_modulation.1", 3)
            blk["joint"] = dict(a_s, norm=norm(f"{p}.norm_s"), joint_attn=self_attn(f"{p}.s_attn"))
            blk["temporal"] = dict(a_t, norm=norm(f"{p}.norm_t"), temporal_attn=self_attn(f"{p}.t_attn"))
            blk["ffn"] = dict(a_m, norm=norm(f"{p}.norm_mlp"))
            if mc.use_graph_bias:
                s = f"{p}.s_attn"
                blk["graph_bias"] = {
                    "E_d": t[f"{s}.graph_dist_embedding.weight"], "w_d": t[f"{s}.graph_dist_proj.weight"].T,
                    "b_d": t[f"{s}.graph_dist_proj.bias"], "s_d": t[f"{s}.graph_dist_scale"],
                    "E_r": t[f"{s}.graph_rel_embedding.weight"], "w_r": t[f"{s}.graph_rel_proj.weight"].T,
                    "b_r": t[f"{s}.graph_rel_proj.bias"], "s_r": t[f"{s}.graph_rel_scale"]}
        params[f"block_{i}"] = blk
    fl = "final_layer"
    w, b = t[f"{fl}.adaLN_modulation.1.weight"], t[f"{fl}.adaLN_modulation.1.bias"]
    params.update({
        "head_norm": norm(f"{fl}.norm_final"),
        "head_adaln": {"W_c": {"kernel": w.T.reshape(d, 2, d), "bias": b.reshape(2, d)}},
        "root_cross_attn": mha(f"{fl}.root_cross_attn", 4),
        "root_norm_q": norm(f"{fl}.root_cross_norm_q"), "root_norm_kv": norm(f"{fl}.root_cross_norm_kv"),
        "root_decoder": mlp2(f"{fl}.root_out"), "joint_decoder": mlp2(f"{fl}.joint_out"),
    })
    _check_tree(params, mc)
    return params


def _check_tree(params, mc) -> None:
    """The converted tree must be exactly the one our TADiT builds for `mc` (paths and shapes)."""
    want = {jax.tree_util.keystr(p): tuple(x.shape)
            for p, x in jax.tree_util.tree_flatten_with_path(param_shapes(TADiT(mc)))[0]}
    got = {jax.tree_util.keystr(p): tuple(np.shape(x))
           for p, x in jax.tree_util.tree_flatten_with_path(params)[0]}
    if want != got:
        diff = sorted(set(want.items()) ^ set(got.items()))
        raise ParamsError(f"converted params do not match the model: {diff[:3]}")
