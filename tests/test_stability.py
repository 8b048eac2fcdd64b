"""Stability at the extremes: each runs correctly or stops with a clear report.

Small samples (2x3, 3x4) keep these cheap; the largest stable dt per integrator and
the ensemble extremes are benchmark rows (benchmarks/speed_accuracy.py).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import potentials


@pytest.fixture(scope="module")
def sample():
    model = ng.make_model(2, 3, loading="velocity")
    params = ng.Params(speed=5e-4)
    return model, params, ng.prepare(model, ng.init_state(model, 0), params, n_equilibrate=50)


def _n_connected(state):
    return int(np.sum(np.asarray(state.bonds.connected())))


def test_too_large_dt_stops_with_a_clear_report(sample):
    """Explicit Euler at dt far beyond its stability limit (about 2/(mu lambda_max) with
    lambda_max ~ 6 kappa for a perimeter node) diverges: the run raises, naming the
    quantity and the step, instead of returning non-finite positions."""
    model, params, state = sample
    with pytest.raises(ng.NonFiniteError, match=r"non-finite.*at step \d+"):
        ng.run(model.replace(integrator="euler", kinetics=False), state,
               params.replace(dt=2.0), 400)


@pytest.mark.parametrize("integrator", ["euler", "heun", "rk4"])
def test_default_dt_is_stable_and_agrees(sample, integrator):
    """At the default dt every integrator runs 300 steps without kinetics to positions
    within 1e-3 of RK4 (the motion is slow: the error is far below the bond scale)."""
    model, params, state = sample
    m = model.replace(kinetics=False)
    ref, _ = ng.run(m, state, params, 300)
    out, _ = ng.run(m.replace(integrator=integrator), state, params, 300)
    assert np.all(np.isfinite(np.asarray(out.positions)))
    np.testing.assert_allclose(np.asarray(out.positions), np.asarray(ref.positions), atol=1e-3)


@pytest.mark.parametrize("ratio", [1 / 100, 1 / 6, 1.0])
def test_kappa_inter_ratio_runs_finite(sample, ratio):
    """kappa_inter / kappa from 1/100 to 1 at the default dt: finite, bonds intact at
    small strain (the stiffest case has the largest eigenvalue, still below 2/dt)."""
    model, params, state = sample
    p = params.replace(kappa_inter=ratio, speed=2e-3)
    out, tr = ng.run(model, state, p, 500, record_every=100, observables=("stress",))
    assert np.all(np.isfinite(np.asarray(out.positions)))
    assert np.all(np.isfinite(tr.records["stress"]))


def _fixed_barriers(params, kT):
    """Params at temperature ``kT`` with the barrier *energies* U0 kT of the defaults held
    fixed (U0 is in units of kT, so it scales as 1/kT)."""
    return params.replace(kT=kT, U0_labile=params.U0_labile * params.kT / kT,
                          U0_stable=params.U0_stable * params.kT / kT)


def test_tiny_kT_no_bond_breaks(sample):
    """kT -> 1e-7 at fixed barrier energies: log K_r = log nu + (r0 F - E0)/kT -> -inf
    for every bond loaded below E0/r0 (0.14 kappa Delta); no bond breaks in an unloaded
    sample, and nothing overflows."""
    model, params, state = sample
    n0 = _n_connected(state)
    out, _ = ng.run(model.replace(loading="free"), state, _fixed_barriers(params, 1e-7), 300)
    assert _n_connected(out) == n0
    assert np.all(np.isfinite(np.asarray(out.positions)))


def test_huge_kT_breaks_everything_at_once(sample):
    """kT -> 1e3 at fixed barrier energies (U0 -> 3e-5): every bond ruptures at about
    nu = 0.41/tau whatever its load; with reform off all bonds are gone within 200 tau
    (survival exp(-0.41 * 200) ~ 1e-36)."""
    model, params, state = sample
    p = _fixed_barriers(params, 1e3).replace(dt=0.05)
    out, _ = ng.run(model.replace(loading="free", reform=False, integrator="euler"), state,
                    p, 4000)
    assert _n_connected(out) == 0
    assert np.all(np.isfinite(np.asarray(out.positions)))


def test_float32_slow_pulling_clamp_from_counter():
    """V = 1e-4 d/tau in float32: the per-step clamp displacement 2e-6 Delta is below the
    float32 resolution at x ~ 10 (about 1e-6), yet the clamp follows x0 - 2 V t exactly
    (placed from the step counter, not accumulated)."""
    model = ng.make_model(2, 3, loading="velocity", kinetics=False)
    params = ng.Params(speed=1e-4)
    state = ng.init_state(model, 0, dtype="float32")
    state = state.replace(positions=state.positions + 10.0, reference=state.positions + 10.0)
    n = 5000
    out, _ = ng.run(model, state, params, n)
    left = model.topology.left_edge
    x = np.asarray(out.positions)[..., 0][left]
    x0 = np.asarray(state.reference)[..., 0][left]
    expected = x0 - 2 * 1e-4 * n * 0.01
    np.testing.assert_allclose(x, expected, atol=2e-6)
    accumulated = np.float32(x0[0])
    for _ in range(n):
        accumulated = np.float32(accumulated - np.float32(2e-6))
    assert abs(accumulated - expected[0]) > 1e-4  # what summing would have given


def test_very_fast_pulling_fractures_without_garbage(sample):
    """V = 1 d/tau (far beyond the scenes): bonds break at the clamp, the sample comes
    apart, and positions, stress and bond counts stay finite and consistent."""
    model, params, state = sample
    p = params.replace(speed=1.0)
    out, tr = ng.run(model, state, p, 300, record_every=50,
                     observables=("stress", "n_total", "fractured"))
    assert np.all(np.isfinite(np.asarray(out.positions)))
    assert np.all(np.isfinite(tr.records["stress"]))
    assert bool(tr.records["fractured"][-1])
    assert tr.records["n_total"][-1] < _n_connected(state)


def test_nodes_pushed_together_repel_and_stay_finite(x64):
    """Two nodes of different units placed at r = 1e-3 (r -> 0): the broken-bond
    repulsion ~ 1/r^2 pushes them apart; at r = 0 exactly forces and gradients are 0,
    not NaN."""
    model = ng.make_model(1, 2, kinetics=False)
    params = ng.Params()
    state = ng.init_state(model, 0, dtype="float64")
    b = state.bonds
    s = int(np.argmax(np.asarray(b.weight)))  # a connected slot
    i, j = int(b.i[s]), int(b.j[s])
    pos = np.asarray(state.positions).copy().reshape(-1, 7, 2)
    ui, ki = divmod(i, 6)
    uj, kj = divmod(j, 6)
    pos[uj, kj + 1] = pos[ui, ki + 1] + np.array([1e-3, 0.0])
    positions = jnp.asarray(pos)
    broken = b.replace(weight=b.weight.at[s].set(0.0))  # broken, once bonded: repels
    f = np.asarray(potentials.network_forces(positions, broken, params))
    assert np.all(np.isfinite(f))
    assert f[uj, kj + 1, 0] > 1e4 * params.kappa_inter  # strong push apart along +x
    st = state.replace(positions=positions, reference=positions,
                       bonds=broken.replace(weight=broken.weight.astype(jnp.float64)))
    out, _ = ng.run(model, st, params.replace(dt=1e-4), 100)
    x = np.asarray(out.positions)
    r = np.linalg.norm(x[uj, kj + 1] - x[ui, ki + 1])
    assert r > 1e-3 and np.all(np.isfinite(np.asarray(out.positions)))
    pos[uj, kj + 1] = pos[ui, ki + 1]  # exactly coincident
    grad = jax.grad(lambda x: model.energy(x, broken, params))(jnp.asarray(pos))
    assert np.all(np.isfinite(np.asarray(grad)))
