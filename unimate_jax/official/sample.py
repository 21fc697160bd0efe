"""The official sampler on a converted model: flow ODE from given noise, CFG, dopri5 or Euler.

Semantics of the official `Sampler.sample_ode` + `ClassifierFreeSampleModel`:
  - the flow runs from t = 0 (noise) to t = 1 (data) over `num_steps` saved times
    `linspace(0, 1, num_steps)` (float32); the sample is the value at t = 1;
  - velocity at (x, t): the denoiser at flow time t for every clip; with `cfg_scale > 1`
    v = v_u + s (v_c - v_u) (v_u: the caption masked, `force_mask`), computed here as ONE
    forward of batch 2B; at `cfg_scale == 1` the official inference samples unconditionally
    (every call masked); a scale below 1 is refused, as officially;
  - `solver="dopri5"`: torchdiffeq's adaptive Dopri5 at atol 1e-6, rtol 1e-3 (`unimate_jax.dopri5`
    follows its stepping: the last step may run past t = 1, the value at 1 is interpolated);
    `solver="euler"`: torchdiffeq's fixed-grid Euler on the same saved times (num_steps - 1
    steps, the velocity taken at each step's start).
Padded joint slots: the denoiser masks them out of every attention and pooling, so the valid
joints' outputs do not depend on them (measured on every family's fixture: 1.7e-6 relative at
most, float32 rounding). The Euler paths therefore integrate only the first `trimmed_slots`
slots: the batch's largest joint count, rounded up to a multiple of `default_slot_multiple()`
(41 of the 71 slots of the v2 families on a 41-joint rig, 48 on an accelerator); the padded
slots of the result hold their initial noise. dopri5 integrates every slot, as officially: its
error norm, and so its steps, include the padded entries. Padded frames are integrated like the
rest (as officially).
"""
from __future__ import annotations

import functools
import json

import jax
import jax.numpy as jnp
import numpy as np

from unimate_jax.dopri5 import dopri5
from unimate_jax.errors import UnimateError
from unimate_jax.official.forward import COND_KEYS, apply

ATOL, RTOL = 1e-6, 1e-3
SOLVERS = ("dopri5", "euler")


class SampleError(UnimateError, ValueError):
    """Bad sampler arguments (unknown solver, cfg_scale below 1, too few steps)."""


def time_grid(num_steps: int) -> np.ndarray:
    """The official saved times: torch.linspace(0, 1, num_steps) in float32."""
    # torch.linspace fills from both ends (start + k step for the first half, end - (n-1-k) step
    # for the second) with a float32 step and float64-exact products; numpy's linspace differs
    # from it by an ulp at some points.
    k = np.arange(num_steps, dtype=np.float64)
    step = float(np.float32(1.0) / np.float32(num_steps - 1))
    grid = np.where(k < num_steps // 2, k * step, 1.0 - (num_steps - 1 - k) * step)
    return grid.astype(np.float32)


def _velocity_fn(params, mc, cond, guided: bool, cfg_scale):
    """v(t, x) of the official sampler; one denoiser call (of batch 2B when guided) per call."""
    if guided:
        cond2 = {k: jnp.concatenate([v, v], axis=0) for k, v in cond.items()}

        def v(t, x):
            b = x.shape[0]
            force = jnp.concatenate([jnp.zeros((b,), bool), jnp.ones((b,), bool)])
            out = apply(params, mc, jnp.concatenate([x, x], axis=0), jnp.full((2 * b,), t),
                        cond2, force)
            out_c, out_u = out[:b], out[b:]
            return out_u + cfg_scale * (out_c - out_u)
        return v

    def v(t, x):
        b = x.shape[0]
        return apply(params, mc, x, jnp.full((b,), t), cond, jnp.ones((b,), bool))
    return v


@functools.lru_cache(maxsize=16)
def _sampler(cfg_json: str, solver: str, num_steps: int, guided: bool, atol: float, rtol: float):
    import ml_collections

    from unimate_jax.inference.model_file import fix_tuples

    mc = ml_collections.ConfigDict(json.loads(cfg_json))
    fix_tuples(mc)
    ts = jnp.asarray(time_grid(num_steps))

    def run(params, cond, noise, cfg_scale):
        v = _velocity_fn(params, mc, cond, guided, cfg_scale)
        x0 = noise.astype(jnp.float32)
        if solver == "euler":
            def step(x, k):
                t0, t1 = ts[k], ts[k + 1]
                return x + (t1 - t0) * v(t0, x), None
            x, _ = jax.lax.scan(step, x0, jnp.arange(num_steps - 1))
            n = jnp.int32(num_steps - 1)
            return x, {"nfe": n, "accepted": n, "rejected": jnp.int32(0), "t_end": ts[-1],
                       "failed": jnp.bool_(False)}
        ys, st = dopri5(v, x0, ts, rtol=rtol, atol=atol)
        return ys[-1], {"nfe": st.nfe, "accepted": st.accepted, "rejected": st.rejected,
                        "t_end": st.t_end, "failed": st.failed}

    return jax.jit(run)


# Conditioning entries with joint-slot axes (after the batch axis): how to trim them.
_SLOT_AXES = {"tpos_first_frame": 1, "tpos_first_frame_parents": 1, "joint_depths": 1,
              "spectral_feats": 1, "joint_names_emb": 1, "joint_relations": 2, "graph_dist": 2}


def default_slot_multiple() -> int:
    """The rounding of the integrated slots, a trade of compiles against padded work: every
    distinct count compiles the sampler again. On CPU a v2 clip takes minutes and its compile
    seconds, so the count is exact (1); on an accelerator a clip takes seconds, so counts share
    multiples of 8."""
    import jax

    return 1 if jax.default_backend() == "cpu" else 8


def trimmed_slots(cond: dict, slots: int, multiple: int | None | str = "auto") -> int:
    """The slots an Euler sample integrates: max n_joints rounded up to `multiple` ("auto":
    `default_slot_multiple()`), at most `slots` (`multiple` None: all of them)."""
    if multiple == "auto":
        multiple = default_slot_multiple()
    if not multiple:
        return int(slots)
    n = int(np.max(np.asarray(cond["n_joints"])))
    return int(min(slots, -(-n // int(multiple)) * int(multiple)))


def trim_cond(cond: dict, n: int) -> dict:
    """`cond` with its joint-slot axes cut to the first `n` slots."""
    out = {}
    for k, v in cond.items():
        axes = _SLOT_AXES.get(k, 0)
        out[k] = v if not axes or v is None else np.asarray(v)[(slice(None),) + (slice(0, n),) * axes]
    return out


def _model_section(model):
    config = model.config
    return config.model if "model" in config else config


def _cond_arrays(cond: dict) -> dict:
    out = {}
    for k in COND_KEYS:
        if k in cond and cond[k] is not None:
            v = np.asarray(cond[k])
            if v.dtype.kind == "f":
                v = v.astype(np.float32)
            elif v.dtype.kind in "iu":
                v = v.astype(np.int32)
            out[k] = jnp.asarray(v)
    return out


def sample(model, cond: dict, noise, cfg_scale: float = 3.0, solver: str = "dopri5",
           num_steps: int = 50, *, atol: float = ATOL, rtol: float = RTOL,
           return_info: bool = False, slot_multiple: int | None | str = "auto"):
    """The official sampler's output (B, J, 12, T) (normalised features) from `noise`.

    model: an `OfficialModel`; cond: official names -> arrays (extra keys ignored); noise
    (B, J, 12, T). With `return_info`, also a dict: `nfe` (velocity evaluations),
    `forwards` (denoiser batch rows / B: 2 per evaluation with CFG), `accepted`, `rejected`,
    `t_end` (end of the last step), `slots` (the slots integrated). slot_multiple: the Euler
    paths integrate `trimmed_slots(cond, J, slot_multiple)` (module docstring; None: every
    slot)."""
    if solver not in SOLVERS:
        raise SampleError(f"unknown solver {solver!r}; choose from {', '.join(SOLVERS)}")
    if num_steps < 2:
        raise SampleError(f"num_steps={num_steps}: the time grid needs at least 2 points")
    if not cfg_scale >= 1.0:
        raise SampleError(f"cfg_scale must be >= 1.0, got {cfg_scale}")
    guided = cfg_scale > 1.0
    mc = _model_section(model)
    fn = _sampler(json.dumps(mc.to_dict(), sort_keys=True, default=list), solver, int(num_steps),
                  guided, float(atol), float(rtol))
    noise = np.asarray(noise, np.float32)
    n = trimmed_slots(cond, noise.shape[1], slot_multiple if solver == "euler" else None)
    x, info = fn(model.params, _cond_arrays(trim_cond(cond, n)), jnp.asarray(noise[:, :n]),
                 jnp.float32(cfg_scale))
    x = np.concatenate([np.asarray(x), noise[:, n:]], axis=1)
    if not return_info:
        return x
    info = {k: (v.item() if hasattr(v, "item") else v) for k, v in jax.device_get(info).items()}
    if info["failed"]:
        raise SampleError("dopri5 ran out of steps before t = 1")
    info["forwards"] = info["nfe"] * (2 if guided else 1)
    info["slots"] = n
    return x, info
