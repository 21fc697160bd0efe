"""The model-free solvers (`unimate_jax.solver`): grids, Euler with pinning, CFG, dopri5 against
torchdiffeq, the refused combinations, the slot cut."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from unimate_jax.solver import (SolverError, check_method, dopri5, euler, guided, integrate,
                                linear_pin, linspace, slot_count, stats_to_dict, unconditional,
                                uniform)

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

    grid = linspace(50)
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
    ts = linspace(50)
    ys, st = jax.jit(lambda y: dopri5(lambda t, y: jnp.asarray(v) * (1.0 + 0 * t), y, jnp.asarray(ts)))(y0)
    st = stats_to_dict(st)
    assert st["t_end"] > 1.1 and st["rejected"] == 0 and st["nfe"] == 2 + 6 * st["accepted"]
    np.testing.assert_allclose(np.asarray(ys), y0[None] + ts[:, None, None] * v[None], atol=1e-5)


def test_time_grid_is_torch_linspace():
    torch = pytest.importorskip("torch")
    for n in (2, 10, 50, 51):
        np.testing.assert_array_equal(linspace(n), torch.linspace(0, 1, n).numpy())



def test_uniform_grid_ends_exactly_at_one():
    for n in (1, 3, 12, 50):
        g = uniform(n)
        assert g.dtype == np.float32 and g.shape == (n + 1,) and g[0] == 0.0 and g[-1] == 1.0
        np.testing.assert_allclose(np.diff(g), 1.0 / n, rtol=1e-5)


def test_euler_integrates_a_linear_field_and_counts_steps():
    """dx/dt = a x: Euler's product (1 + a h)^N exactly (up to float32), N evaluations."""
    x0 = np.array([1.0, -2.0], np.float32)
    for ts in (uniform(10), linspace(11)):
        x, info = jax.jit(lambda x: integrate(lambda x, t: 0.5 * x, x, jnp.asarray(ts)))(x0)
        want = x0 * np.prod(1.0 + 0.5 * np.diff(ts.astype(np.float64)))
        np.testing.assert_allclose(np.asarray(x), want, rtol=1e-6)
        assert int(info["nfe"]) == len(ts) - 1 and not bool(info["failed"])


def test_pinned_entries_ride_the_line_and_end_on_the_known_values():
    rng = np.random.default_rng(0)
    x0 = rng.standard_normal((2, 3, 4)).astype(np.float32)
    known = rng.standard_normal((2, 3, 4)).astype(np.float32)
    mask = np.zeros((2, 3, 1), bool)
    mask[:, 0] = True
    seen = []

    def f(x, t):  # records the held row's value at each evaluation time
        jax.debug.callback(lambda a, b: seen.append((float(b), np.asarray(a))), x[0, 0], t)
        return -x + 0.3

    x = euler(f, jnp.asarray(x0), jnp.asarray(uniform(4)), linear_pin(jnp.asarray(x0), known, mask))
    x = np.asarray(x)
    np.testing.assert_array_equal(x[:, 0], known[:, 0])          # exact at t = 1
    for t, row in seen:                                           # on the line before each step
        np.testing.assert_allclose(row, (1 - t) * x0[0, 0] + t * known[0, 0], rtol=1e-6, atol=1e-6)
    free = np.asarray(euler(f, jnp.asarray(x0), jnp.asarray(uniform(4))))
    assert not np.allclose(x[:, 1:], known[:, 1:])
    assert np.abs(x[:, 1:] - free[:, 1:]).max() < 1e-6           # the field is per-entry: untouched


def test_guidance_is_one_call_of_both_halves():
    calls = []

    def velocity(params, x, t, cond, uncond):
        calls.append(x.shape[0])
        return params * x + jnp.where(uncond[:, None], 0.0, cond["c"])

    x = jnp.ones((3, 2))
    cond = {"c": jnp.arange(3.0)[:, None] * jnp.ones((3, 2))}
    v = guided(velocity, 2.0, cond, 2.5)(x, 0.0)
    assert calls == [6]                                           # one call of batch 2B
    np.testing.assert_allclose(np.asarray(v), 2.0 + 2.5 * np.asarray(cond["c"]))
    np.testing.assert_allclose(np.asarray(unconditional(velocity, 2.0, cond)(x, 0.0)), 2.0)


def test_refused_combinations_are_one_line_errors():
    with pytest.raises(SolverError, match="unknown solver 'rk4'"):
        check_method("rk4")
    with pytest.raises(SolverError, match="Euler"):
        check_method("dopri5", held=True)
    with pytest.raises(SolverError, match="170 model evaluations against 20"):
        check_method("dopri5", precision="bfloat16")
    assert check_method("euler", held=True, precision="bfloat16") == "euler"
    with pytest.raises(SolverError):
        integrate(lambda x, t: x, jnp.ones(2), jnp.asarray(uniform(2)), method="dopri5",
                  pin=lambda x, t: x)


def test_slot_count_rounds_up_and_caps():
    assert slot_count(41, 71, 1) == 41 and slot_count(41, 71, 8) == 48
    assert slot_count(41, 44, 8) == 44 and slot_count(41, 71, None) == 71
    assert slot_count(3, 71, 0) == 71
