"""Model-free flow solvers: every sampler of every model family integrates through here.

A family hands over its denoiser as `velocity(params, x, t, cond, uncond) -> v` (x and v of one
shape, t a float32 scalar, uncond (B,) bool: the rows to run without the caption). This package
knows nothing of models or layouts:

  - `grids`: time grids (`uniform`: k / N, the paper's; `linspace`: torch's float32 linspace,
    the release's);
  - `guidance`: CFG as a wrapper of any velocity (`guided`: both halves in ONE call of batch 2B,
    `unconditional`);
  - `euler`: Euler over a grid in one `lax.scan`, with held values pinned to the linear path
    (`linear_pin`, the replacement update of keyframes, editing and expansion);
  - `dopri5`: the adaptive Dormand-Prince of torchdiffeq in one `lax.while_loop`;
  - `slots`: the slot cut (integrate only the joint slots up to the batch's largest rig);
  - `integrate`: one entry point over both methods with the evaluation count.

    f = guided(velocity, params, cond, cfg_scale)
    x, info = integrate(f, x0, uniform(50), method="euler", pin=linear_pin(x0, known, mask))
"""
from unimate_jax.solver.dopri5 import Dopri5Stats, dopri5, stats_to_dict
from unimate_jax.solver.euler import euler, linear_pin
from unimate_jax.solver.grids import linspace, uniform
from unimate_jax.solver.guidance import guided, unconditional
from unimate_jax.solver.integrate import METHODS, SolverError, check_method, integrate
from unimate_jax.solver.slots import default_slot_multiple, slot_count

__all__ = ["Dopri5Stats", "METHODS", "SolverError", "check_method", "default_slot_multiple",
           "dopri5", "euler", "guided", "integrate", "linear_pin", "linspace", "slot_count",
           "stats_to_dict", "unconditional", "uniform"]
