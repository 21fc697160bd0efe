"""The official sampler on a converted model: flow ODE from given noise, CFG, dopri5 or Euler.

Semantics of the official `Sampler.sample_ode` + `ClassifierFreeSampleModel`:
  - the flow runs from t = 0 (noise) to t = 1 (data) over `num_steps` saved times
    `linspace(0, 1, num_steps)` (float32); the sample is the value at t = 1;
  - velocity at (x, t): the denoiser at flow time t for every clip; with `cfg_scale > 1`
    v = v_u + s (v_c - v_u) (v_u: the caption masked, `force_mask`), computed here as ONE
    forward of batch 2B; at `cfg_scale == 1` the official inference samples unconditionally
    (every call masked); a scale below 1 is refused, as officially;
  - `solver="dopri5"`: torchdiffeq's adaptive Dopri5 at atol 1e-6, rtol 1e-3 (`solver.dopri5`
    follows its stepping: the last step may run past t = 1, the value at 1 is interpolated);
    `solver="euler"`: torchdiffeq's fixed-grid Euler on the same saved times (num_steps - 1
    steps, the velocity taken at each step's start);
  - held values (`replacement_sample`): the official replacement-style Euler, `num_steps` steps
    on linspace(0, 1, num_steps + 1) with the held entries pinned to the linear path at the
    start and after every step.
Everything numeric is the model-free `unimate_jax.solver` (grid, CFG wrapper, Euler, dopri5,
pinning, slot cut); this module binds the official denoiser to it.
Padded joint slots: the denoiser masks them out of every attention and pooling, so the valid
joints' outputs do not depend on them (measured on every family's fixture: 1.7e-6 relative at
most, float32 rounding). The Euler paths therefore integrate only the first `trimmed_slots`
slots: the batch's largest joint count, rounded up to a multiple of
`solver.default_slot_multiple()`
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
import ml_collections
import numpy as np

from unimate_jax.config_loading import fix_tuples, model_section
from unimate_jax.official.forward import COND_KEYS, apply
from unimate_jax.solver import (SolverError, check_method, guided, integrate, linear_pin,
                                linspace, slot_count, unconditional)
from unimate_jax.solver.integrate import ATOL, RTOL


class SampleError(SolverError):
    """Bad sampler arguments (unknown solver, cfg_scale below 1, too few steps)."""


def velocity(mc):
    """The official denoiser as a solver velocity `v(params, x, t, cond, uncond)` (x (B, J, 12, T),
    uncond: the official `force_mask`)."""
    def v(params, x, t, cond, uncond):
        return apply(params, mc, x, jnp.full((x.shape[0],), t), cond, uncond)
    return v


@functools.lru_cache(maxsize=16)
def _sampler(cfg_json: str, solver: str, guided_: bool, atol: float, rtol: float):
    """jit(run(params, cond, noise, ts, cfg_scale, known, mask) -> (x, info)) for one config."""
    mc = ml_collections.ConfigDict(json.loads(cfg_json))
    fix_tuples(mc)
    v = velocity(mc)

    def run(params, cond, noise, ts, cfg_scale, known, mask):
        # The release samples unconditionally at scale 1 (every call masked), guided above it.
        f = guided(v, params, cond, cfg_scale) if guided_ else unconditional(v, params, cond)
        pin = None if known is None else linear_pin(noise, known, mask)
        return integrate(f, noise, ts, method=solver, pin=pin, rtol=rtol, atol=atol)

    return jax.jit(run)


# Conditioning entries with joint-slot axes (after the batch axis): how to trim them.
_SLOT_AXES = {"tpos_first_frame": 1, "tpos_first_frame_parents": 1, "joint_depths": 1,
              "spectral_feats": 1, "joint_names_emb": 1, "joint_relations": 2, "graph_dist": 2}


def trimmed_slots(cond: dict, slots: int, multiple: int | None | str = "auto") -> int:
    """The slots an Euler sample integrates: `solver.slot_count` of the batch's largest
    `n_joints` ("auto": `solver.default_slot_multiple()`; None: all of them)."""
    return slot_count(int(np.max(np.asarray(cond["n_joints"]))), slots, multiple)


def trim_cond(cond: dict, n: int) -> dict:
    """`cond` with its joint-slot axes cut to the first `n` slots."""
    out = {}
    for k, v in cond.items():
        axes = _SLOT_AXES.get(k, 0)
        out[k] = v if not axes or v is None else np.asarray(v)[(slice(None),) + (slice(0, n),) * axes]
    return out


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


def _check(cfg_scale: float, num_steps: int, least: int) -> None:
    if num_steps < least:
        raise SampleError(f"num_steps={num_steps}: the time grid needs at least {least + 1} points")
    if not cfg_scale >= 1.0:
        raise SampleError(f"cfg_scale must be >= 1.0, got {cfg_scale}")


def _run(model, cond, noise, ts, cfg_scale, solver, n, known=None, mask=None, atol=ATOL, rtol=RTOL):
    """(x (B, J, 12, T) with the slots past n holding their noise, info) of one sampler call."""
    mc = model_section(model.config)
    fn = _sampler(json.dumps(mc.to_dict(), sort_keys=True, default=list), solver,
                  cfg_scale > 1.0, float(atol), float(rtol))
    noise = np.asarray(noise, np.float32)
    cut = (lambda a: None if a is None else jnp.asarray(a[:, :n]))
    x, info = fn(model.params, _cond_arrays(trim_cond(cond, n)), jnp.asarray(noise[:, :n]),
                 jnp.asarray(ts), jnp.float32(cfg_scale),
                 cut(None if known is None else np.asarray(known, np.float32)),
                 cut(None if mask is None else np.asarray(mask, bool)))
    return np.concatenate([np.asarray(x), noise[:, n:]], axis=1), info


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
    try:
        check_method(solver)
    except SolverError as e:
        raise SampleError(str(e)) from None
    _check(cfg_scale, num_steps, 2)
    n = trimmed_slots(cond, np.shape(noise)[1], slot_multiple if solver == "euler" else None)
    x, info = _run(model, cond, noise, linspace(num_steps), cfg_scale, solver, n, atol=atol, rtol=rtol)
    if not return_info:
        return x
    info = {k: (v.item() if hasattr(v, "item") else v) for k, v in jax.device_get(info).items()}
    if info["failed"]:
        raise SampleError("dopri5 ran out of steps before t = 1")
    info["forwards"] = info["nfe"] * (2 if cfg_scale > 1.0 else 1)
    info["slots"] = n
    return x, info


def replacement_sample(model, cond: dict, noise, known, mask, cfg_scale: float = 3.0,
                       num_steps: int = 50) -> np.ndarray:
    """(B, J, 12, T): the official replacement-style Euler from `noise`, `num_steps` steps on
    linspace(0, 1, num_steps + 1), the `mask`ed entries pinned to the linear path toward
    `known` (all (B, J, 12, T)); CFG as `sample`; only the `trimmed_slots` are integrated, the
    padded slots of the result hold their initial noise."""
    _check(cfg_scale, num_steps, 1)
    n = trimmed_slots(cond, np.shape(noise)[1])
    x, _ = _run(model, cond, noise, linspace(num_steps + 1), cfg_scale, "euler", n, known, mask)
    return x
