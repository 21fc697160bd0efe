"""The jitted Euler/CFG sampler: step count, 2B batching, known values, no recompiles, and an
end-to-end overfit (train 2 clips with the flow loss, sample them back)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from unimate_jax import flow
from unimate_jax.data.batch import Batch, MotionBatch
from unimate_jax.model.tadit import TADiT, init_params
from unimate_jax.model.toy import perturb_zero_params, toy_skeleton_batch
from unimate_jax.rotations import axis_angle_to_matrix, matrix_to_rot6d
from unimate_jax.sampling import make_sampler

ROOT = Path(__file__).resolve().parents[1]
FAST = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}
T = 6


def load_tiny(variant=""):
    spec = importlib.util.spec_from_file_location("tiny_config", ROOT / "configs/tiny.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.get_config(variant)


class CountingModel:
    """The real TADiT, plus a host callback that records the batch size of every forward."""

    def __init__(self, model):
        self.model, self.calls = model, []

    def apply(self, variables, x, *args):
        jax.debug.callback(lambda n: self.calls.append(int(n)), x.shape[0])
        return self.model.apply(variables, x, *args)


@pytest.fixture(scope="module")
def setup():
    cfg = load_tiny()
    model = TADiT(cfg.model)
    params = init_params(model, jax.random.key(0))
    params = perturb_zero_params(params, seed=1)  # open the zero-init head and gates
    counting = CountingModel(model)
    sample = make_sampler(counting, cfg, compiler_options=FAST if jax.default_backend() == "cpu" else None)
    rng = np.random.default_rng(0)
    text = rng.normal(size=(2, 3, cfg.model.text_dim)).astype(np.float32)
    cond = dict(text_tokens=text, text_mask=np.ones((2, 3), bool),
                frame_mask=np.array([[True] * T, [True] * 4 + [False] * 2]))
    return cfg, params, counting, sample, cond


def skeletons(cfg, sizes=(5, 7), seed=0):
    trees = {3: [0, 0, 1], 5: [0, 0, 0, 1, 2], 6: [0, 0, 1, 1, 2, 2], 7: [0, 0, 0, 1, 1, 2, 5]}
    return toy_skeleton_batch([trees[n] for n in sizes], 8, cfg.model, seed=seed)


def test_steps_cfg_batching_and_no_recompile(setup):
    cfg, params, counting, sample, cond = setup
    skel = skeletons(cfg)
    counting.calls.clear()
    out = np.asarray(sample(params, jax.random.key(0), skel, num_steps=5, **cond))
    jax.effects_barrier()
    assert counting.calls == [4] * 5            # one forward of batch 2B per Euler step
    assert out.shape == (2, T, 8, 12) and np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[0, :, 5:], 0.0)   # padded joints
    np.testing.assert_array_equal(out[1, 4:], 0.0)      # padded frames
    assert np.std(out[0, :, :5]) > 1e-2
    # Another skeleton of the same bucket, another cfg scale and seed: same compiled function.
    other = skeletons(cfg, sizes=(3, 6), seed=1)
    out2 = np.asarray(sample(params, jax.random.key(1), other, cfg_scale=1.5, num_steps=5, **cond))
    assert sample.jitted._cache_size() == 1
    assert np.abs(out2[0, :, :3] - out[0, :, :3]).max() > 1e-3


def test_cfg_scale_zero_ignores_text(setup):
    cfg, params, _, sample, cond = setup
    skel = skeletons(cfg)
    other = dict(cond, text_tokens=cond["text_tokens"] * -1.0)
    run = lambda c, s: np.asarray(sample(params, jax.random.key(2), skel, cfg_scale=s, num_steps=5, **c))
    np.testing.assert_allclose(run(cond, 0.0), run(other, 0.0), atol=1e-6)   # pure unconditional
    assert np.abs(run(cond, 3.0) - run(other, 3.0)).max() > 1e-3
    assert np.abs(run(cond, 3.0) - run(cond, 1.0)).max() > 1e-3


def test_known_values_are_kept_exactly(setup):
    cfg, params, _, sample, cond = setup
    skel = skeletons(cfg)
    rng = np.random.default_rng(3)
    known = rng.normal(size=(2, T, 8, 12)).astype(np.float32)
    free = np.asarray(sample(params, jax.random.key(4), skel, num_steps=5, **cond))
    frames = np.zeros((2, T, 1), bool)
    frames[:, [0, 3]] = True                                  # keyframes (broadcast over joints)
    joints = np.zeros((2, 1, 8), bool)
    joints[:, :, [1, 2]] = True                               # editing: joints held fixed
    for mask in (frames, joints):
        out = np.asarray(sample(params, jax.random.key(4), skel, known_values=known, known_mask=mask,
                                num_steps=5, **cond))
        full = np.broadcast_to(mask, (2, T, 8)) & cond["frame_mask"][:, :, None] & skel.joint_mask[:, None, :]
        np.testing.assert_array_equal(out[full], known[full])
        free_entries = ~np.broadcast_to(mask, (2, T, 8)) & cond["frame_mask"][:, :, None] & skel.joint_mask[:, None, :]
        assert np.abs(out[free_entries] - free[free_entries]).max() > 1e-4  # the constraint propagates
    assert sample.jitted._cache_size() == 2  # both mask shapes share one compile


def test_wrong_input_shapes_are_one_batch_error_before_tracing(setup):
    """`sample` checks its inputs on the host (model/batch.py), so a wrong shape names the field
    instead of failing inside the traced model; nothing is compiled for it."""
    from unimate_jax.data.batch import BatchError

    cfg, params, _, sample, cond = setup
    skel = skeletons(cfg)
    compiled = sample.jitted._cache_size()
    bad_text = dict(cond, text_tokens=cond["text_tokens"][..., :-1])           # width != text_dim
    bad_frames = dict(cond, frame_mask=cond["frame_mask"][:1])                  # batch 1 != 2
    for kwargs, field in ((bad_text, "text_tokens"), (bad_frames, "frame_mask")):
        with pytest.raises(BatchError, match=field):
            sample(params, jax.random.key(0), skel, num_steps=2, **kwargs)
    with pytest.raises(BatchError, match="skeleton.name_emb"):
        sample(params, jax.random.key(0), skel.replace(name_emb=skel.name_emb[..., :3]),
               num_steps=2, **cond)
    with pytest.raises(BatchError, match="noise"):
        sample(params, jax.random.key(0), skel, num_steps=2, noise=np.zeros((2, T, 8, 11)), **cond)
    assert sample.jitted._cache_size() == compiled


def _smooth_clips(rng, j):
    t = np.arange(T)[None, :, None, None]
    x1 = (rng.uniform(0.5, 1.5, size=(2, 1, j, 12))
          * np.sin(0.6 * t + rng.uniform(0, 6.3, size=(2, 1, j, 12)))).astype(np.float32)
    axis = rng.normal(size=(2, 1, j, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = rng.uniform(-2, 2, size=(2, 1, j, 1)) + 0.2 * t
    x1[..., 3:9] = matrix_to_rot6d(axis_angle_to_matrix(axis * angle))
    return x1


def test_tiny_model_overfits_two_clips_and_samples_them_back():
    cfg = load_tiny()
    cfg.flow.p_uncond = 0.0
    model = TADiT(cfg.model)
    params = init_params(model, jax.random.key(0))
    rng = np.random.default_rng(0)
    skel = toy_skeleton_batch([[0, 0, 0, 1]] * 2, 4, cfg.model)
    x1 = _smooth_clips(rng, 4)
    text = rng.normal(size=(2, 2, cfg.model.text_dim)).astype(np.float32)
    rep = lambda a: np.concatenate([a] * 8, 0)  # 8 copies: less noisy gradients, one forward
    batch = Batch(skeleton=jax.tree.map(rep, skel),
                  motion=MotionBatch(x1=rep(x1), frame_mask=np.ones((16, T), bool),
                                     text_tokens=rep(text), text_mask=np.ones((16, 2), bool)))
    steps = 400
    tx = optax.chain(optax.clip_by_global_norm(1.0),
                     optax.adam(optax.warmup_cosine_decay_schedule(0.0, 1e-2, 20, steps, 5e-4)))

    @jax.jit
    def train(params):
        def step(carry, i):
            p, opt = carry
            (_, m), g = jax.value_and_grad(
                lambda q: flow.loss_fn(q, model.apply, batch, jax.random.fold_in(jax.random.key(1), i), cfg),
                has_aux=True)(p)
            updates, opt = tx.update(g, opt, p)
            return (optax.apply_updates(p, updates), opt), m["total"]
        (params, _), losses = jax.lax.scan(step, (params, tx.init(params)), jnp.arange(steps))
        return params, losses

    params, losses = train(params)
    losses = np.asarray(losses)
    assert losses[:5].mean() / losses[-20:].mean() > 10.0, (losses[:5].mean(), losses[-20:].mean())
    sample = make_sampler(model, cfg)
    out = np.asarray(sample(params, jax.random.key(5), skel, text, np.ones((2, 2), bool),
                            np.ones((2, T), bool), cfg_scale=1.0, num_steps=16))
    err = np.array([[((out[i] - x1[k]) ** 2).mean() for k in range(2)] for i in range(2)])
    assert err[0, 0] < 0.05 * err[0, 1] and err[1, 1] < 0.05 * err[1, 0], err


def _loop_body_ops(hlo: str) -> list[str]:
    """Opcode of every instruction in the Euler scan's while body (and what it calls)."""
    import re

    comps, cur = {}, None
    for line in hlo.splitlines():
        m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
        if m:
            cur = m.group(1)
            comps[cur] = []
        elif cur:
            comps[cur].append(line)

    def walk(name, seen):
        out = []
        for line in comps.get(name, []):
            m = re.search(r"= (\S+) ([a-z][\w\-]*)\(", line)
            if m:
                out.append((m.group(2), line))
            for c in re.findall(r"(?:calls|to_apply|body|condition)=%?([\w.\-]+)", line):
                if c not in seen:
                    seen.add(c)
                    out += walk(c, seen)
        return out

    # The scan is the while loop with the known trip count `num_steps` (the RNG has its own).
    names = re.findall(r'while\(.*?body=%?([\w.\-]+).*?"known_trip_count":\{"n":"7"\}', hlo)
    assert len(names) == 1, names
    return walk(names[0], set())


def test_scan_invariant_work_is_computed_once_per_call(setup):
    """Everything that does not depend on x or tau (graph-bias tables, Spec-RoPE angles, text
    and name projections, skeleton tokens, topological conditioner) runs outside the 7-step loop:
    XLA hoists it out of the compiled scan (full optimisation, as Animator compiles it)."""
    cfg, params, counting, _, cond = setup
    skel = skeletons(cfg)
    sample = make_sampler(counting.model, cfg)
    hlo = sample.jitted.lower(params, jax.random.key(0), skel, cond["text_tokens"], cond["text_mask"],
                              cond["frame_mask"], None, None, jnp.asarray(3.0), None,
                              num_steps=7).compile().as_text()
    body = _loop_body_ops(hlo)
    opcodes = [op for op, _ in body]
    assert "dot" in opcodes  # the per-step forward is in there
    assert "gather" not in opcodes  # graph-bias table lookups
    # cos/sin: only the flow-time embedding; the RoPE rotations of joints and frames are hoisted
    assert opcodes.count("sine") == 1 and opcodes.count("cosine") == 1, opcodes
    width = cfg.model.text_dim  # 384 (MiniLM): text tokens and joint-name embeddings
    assert width not in (cfg.model.d_model, cfg.model.ffn_dim)
    assert not [line for op, line in body if op == "dot" and f",{width}]" in line or f"[{width}," in line]
