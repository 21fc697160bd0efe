"""One entry point over the solvers: `integrate(f, x0, ts, method=...) -> (x, info)`."""
from __future__ import annotations

import jax.numpy as jnp

from unimate_jax.errors import UnimateError
from unimate_jax.solver.dopri5 import dopri5
from unimate_jax.solver.euler import euler

METHODS = ("euler", "dopri5")
ATOL, RTOL = 1e-6, 1e-3   # torchdiffeq's dopri5 tolerances, as the release samples


class SolverError(UnimateError, ValueError):
    """An impossible solver request (unknown method, held values with dopri5, bf16 dopri5)."""


def check_method(method: str, *, held: bool = False, precision: str | None = None) -> str:
    """`method`, or one SolverError for a combination the solvers cannot serve."""
    if method not in METHODS:
        raise SolverError(f"unknown solver {method!r}; choose from {', '.join(METHODS)}")
    if method == "dopri5" and held:
        raise SolverError("held values (keyframes, editing, expansion) need the Euler solver: "
                          "the replacement update pins them after every fixed step")
    if method == "dopri5" and precision == "bfloat16":
        # bf16 rounds the velocity to ~4e-3 relative, above dopri5's rtol 1e-3: the error estimate
        # measures that noise, not the flow, and the step size collapses (170 evaluations against
        # float32's 20 on the v2 model, twice the float32 time).
        raise SolverError("dopri5 with bfloat16: the bf16 velocity's rounding (~4e-3) is above "
                          "dopri5's rtol 1e-3, so its steps collapse (170 model evaluations "
                          "against 20); use --solver euler with bfloat16, or float32 with dopri5")
    return method


def integrate(f, x0, ts, *, method: str = "euler", pin=None, rtol: float = RTOL,
              atol: float = ATOL):
    """(x at ts[-1], info) for dx/dt = f(x, t) from x0 at ts[0] (traceable).

    euler: len(ts) - 1 steps, `pin` (a `euler.linear_pin`) after each; dopri5: adaptive steps,
    each saved time read from the covering step's interpolant (no pinning). info: nfe
    (evaluations of f), accepted, rejected, t_end, failed (jnp scalars)."""
    if method == "euler":
        x = euler(f, x0, ts, pin)
        n = jnp.int32(jnp.shape(ts)[0] - 1)
        return x, {"nfe": n, "accepted": n, "rejected": jnp.int32(0),
                   "t_end": jnp.asarray(ts, jnp.float32)[-1], "failed": jnp.bool_(False)}
    check_method(method, held=pin is not None)
    ys, st = dopri5(lambda t, x: f(x, t), x0, ts, rtol=rtol, atol=atol)
    return ys[-1], {"nfe": st.nfe, "accepted": st.accepted, "rejected": st.rejected,
                    "t_end": st.t_end, "failed": st.failed}
