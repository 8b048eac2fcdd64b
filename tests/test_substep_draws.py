"""Draws of a coarse step shared with the fine steps it spans (``draws.substep_uniform``,
``Model.draw_substeps``, the fast preset): uniform on their own, and firing the events
of a fine run of the same key in the same windows."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import nanogel_jax as ng
from nanogel_jax import draws
from nanogel_jax.presets import PRESETS, preparation_model

KEY = jnp.array([2024, 77], jnp.uint32)


def test_one_substep_is_the_steps_own_draw():
    for impl in draws.IMPLS:
        key = jax.random.PRNGKey(3) if impl == "threefry" else KEY
        np.testing.assert_array_equal(draws.substep_uniform(key, 11, 500, jnp.float32, impl, 1),
                                      draws.uniform(key, 11, 500, jnp.float32, impl))


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("k", [2, 4, 7])
def test_combined_draws_are_uniform(dtype, k):
    """v = 1 - (1 - min u)^k is uniform on (0, 1) (KS test on 2e5 draws), in both
    precisions, never 0 or 1; near 0 it keeps float32's resolution (the fraction
    below 1e-4 within 4 standard errors of 1e-4)."""
    with jax.enable_x64(dtype == "float64"):
        n = 200_000
        v = np.asarray(draws.substep_uniform(KEY, 5, n, dtype, "hash", k), float)
        assert v.dtype == float and 0 < v.min() and v.max() < 1
        assert stats.kstest(v, "uniform").pvalue > 1e-3
        q = 1e-4
        assert abs(np.mean(v < q) - q) < 4 * np.sqrt(q * (1 - q) / n)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("k", [2, 4, 8])
def test_doubled_draws_are_the_power_law_to_a_few_ulp(dtype, k):
    """For k a power of two the combined draw is taken by doublings v -> v(2 - v): it
    is 1 - (1 - min u)^k, computed in float64 from the same minimum, within 4 ulp."""
    with jax.enable_x64(dtype == "float64"):
        n = 100_000
        us = np.stack([np.asarray(draws.uniform(KEY, k * 3 + j, n, dtype), np.float64)
                       for j in range(k)])
        v = np.asarray(draws.substep_uniform(KEY, 3, n, dtype, "hash", k), np.float64)
        want = -np.expm1(k * np.log1p(-us.min(axis=0)))
        want = np.minimum(want, 1.0 - np.finfo(dtype).epsneg)
        assert np.max(np.abs(v - want) / want) < 4 * np.finfo(dtype).eps


def test_a_coarse_event_fires_where_a_fine_substep_does(x64):
    """v < p exactly when some substep's u_j < 1 - (1 - p)^(1/k): the coarse step's
    probability p spread evenly over its k substeps."""
    k, n = 4, 100_000
    u = np.stack([np.asarray(draws.uniform(KEY, 4 * 9 + j, n, jnp.float64)) for j in range(k)])
    v = np.asarray(draws.substep_uniform(KEY, 9, n, jnp.float64, "hash", k))
    for p in (1e-6, 1e-3, 0.1, 0.5, 0.99):
        fine = (u < -np.expm1(np.log1p(-p) / k)).any(axis=0)
        np.testing.assert_array_equal(v < p, fine)


def _break_steps(dt, n_steps, substeps, n=3000, rate_dt=2e-3):
    """First step at which each of ``n`` independent stable bonds at a fixed length
    breaks, at step ``dt``, with draws of ``substeps`` (no reform; K_r dt' = rate_dt for
    dt' = 0.01)."""
    from test_kinetics import _independent_table, _r_for_tension, _run_kinetics

    p = ng.Params(dt=dt)
    target = np.log(rate_dt / 0.01)
    T = (target - 0.5 * np.log(p.kappa_inter) + p.U0_stable) * p.kT / p.r0
    r = jnp.full(n, float(_r_for_tension(np.array([T]), p.kappa_inter)[0]))
    table = _independent_table(n, jnp.float64).replace(labile=jnp.zeros(n, bool))
    _, conn = _run_kinetics(table, r, p, n_steps, "hash", reform=False, substeps=substeps)
    conn = np.asarray(conn)
    assert (~conn[-1]).mean() > 0.99
    return np.argmax(~conn, axis=0)


def test_a_coarse_run_breaks_each_bond_in_the_window_of_the_fine_run(x64):
    """Bonds at a constant rupture rate, pulled through one run at dt = 0.01 and one at
    dt = 0.04 with the draws of four substeps: each bond breaks in the coarse step that
    spans its fine break step (1 - exp(-K dt) spread over four substeps is exactly the
    fine step's probability). Drawing their own numbers, the coarse run agrees only by
    chance."""
    fine = _break_steps(0.01, 12000, 1)
    coupled = _break_steps(0.04, 3000, 4)
    own = _break_steps(0.04, 3000, 1)
    assert np.mean(coupled == fine // 4) > 0.999
    assert np.mean(own == fine // 4) < 0.1


def test_the_preparation_draws_its_own_numbers():
    """Every preset prepares with the default integrator and the default's own draws."""
    model = ng.make_model(2, 3, draw_substeps=PRESETS["fast"]["draw_substeps"],
                          integrator="euler")
    prep = preparation_model(model)
    assert (prep.integrator, prep.draw_substeps) == ("rk4", 1)
    fast, params = ng.with_preset("fast", ng.make_model(2, 3), ng.Params())
    assert (fast.integrator, fast.draw_substeps, params.dt) == ("euler", 2, 0.02)
    faster, params = ng.with_preset("faster", ng.make_model(2, 3), ng.Params())
    assert (faster.integrator, faster.draw_substeps, params.dt) == ("euler", 4, 0.04)
    with pytest.raises(ValueError, match="preset must be one of"):
        ng.with_preset("fastest", fast, params)


@pytest.mark.parametrize("bad", [0, -1, 65, 2.0, True])
def test_draw_substeps_is_refused_outside_its_range(bad):
    with pytest.raises(ValueError, match=r"draw_substeps must be an integer in \[1, 64\]"):
        ng.make_model(2, 3, draw_substeps=bad)

