import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import nanogel_jax as ng
from nanogel_jax import draws, incident, kinetics, potentials
from nanogel_jax.params import LSM_A
from nanogel_jax.state import BondTable


def _r_for_tension(T, kappa):
    """Invert T = kappa (r - a/(2 r^2)) for r > 1 (Newton)."""
    r = np.maximum(1.0 + T / (3 * kappa), T / kappa)
    for _ in range(60):
        f = kappa * (r - LSM_A / (2 * r * r)) - T
        r = r - f / (kappa * (1 + LSM_A / r**3))
    return r


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("scheme", kinetics.SCHEMES)
def test_probabilities_finite_and_bounded(dtype, scheme):
    with jax.enable_x64(dtype == "float64"):
        params = ng.Params().astype(dtype)
        tensions = np.concatenate([[0.0], np.logspace(-8, 6, 400)])
        r = jnp.asarray(np.concatenate([_r_for_tension(tensions, 1 / 6),
                                        np.linspace(0.5, 2.5, 200)]), dtype)
        for labile in (True, False):
            lab = jnp.full(r.shape, labile)
            lkr = kinetics.log_rupture_rate(r, lab, params)
            lkf = kinetics.log_reform_rate(r, lab, params)
            pb, pf = kinetics.step_probabilities(lkr, lkf, params.dt, scheme)
            for p in (pb, pf):
                p = np.asarray(p)
                assert p.dtype == np.dtype(dtype)
                assert np.all(np.isfinite(p)) and np.all((p >= 0) & (p <= 1))
            assert float(pb[-201]) == pytest.approx(1.0)  # T = 1e6: certain rupture


def test_event_probability_matches_step_probabilities(x64):
    params = ng.Params()
    r = jnp.linspace(0.6, 2.1, 301)
    for labile in (True, False):
        lab = jnp.full(r.shape, labile)
        bonds = _independent_table(r.shape[0], jnp.float64).replace(labile=lab)
        for scheme in kinetics.SCHEMES:
            pb, pf = kinetics.slot_probabilities(r, bonds, params, scheme, "published")
            on = kinetics.event_probability(r, jnp.ones(r.shape, bool), bonds, params, scheme,
                                            "published")
            off = kinetics.event_probability(r, jnp.zeros(r.shape, bool), bonds, params, scheme,
                                             "published")
            np.testing.assert_allclose(on, pb, rtol=1e-12, atol=1e-300)
            np.testing.assert_allclose(off, pf, rtol=1e-12, atol=1e-300)


def test_detailed_balance_closed_forms(x64):
    p = ng.Params()
    k = p.kappa_inter
    r = jnp.linspace(0.8, 1.9, 50)
    lab = jnp.ones(r.shape, bool)
    lkr = kinetics.log_rupture_rate(r, lab, p)
    # published pair: log(nu/Kf0) + [r0 F - k x (r0 - x/2)]/kT - U0
    x = r - 1.0
    F = np.maximum(0.0, k * (r - 1.0 / r**2))
    closed = (np.log(1.0 / p.reform_labile) + (p.r0 * F - k * x * (p.r0 - x / 2)) / p.kT
              - p.U0_labile)
    np.testing.assert_allclose(lkr - kinetics.log_reform_rate(r, lab, p, "published"), closed,
                               rtol=1e-12, atol=1e-9)
    # consistent law: log(nu/Kf0) + (U(r) - U(1))/kT - U0, exact for the LSM potential
    dU = np.asarray(potentials.lsm_energy(r, k) - potentials.lsm_energy(1.0, k))
    closed = np.log(1.0 / p.reform_labile) + dU / p.kT - p.U0_labile
    np.testing.assert_allclose(lkr - kinetics.log_reform_rate(r, lab, p, "consistent"), closed,
                               rtol=1e-12, atol=1e-9)
    # stable bonds with zero prefactor never reform
    assert np.all(np.isneginf(np.asarray(kinetics.log_reform_rate(r, ~lab, p))))


def test_unloaded_bond_survives_1e5_steps():
    """Analytically: P(break within 1e5 steps) <= 1e5 p_break < 1e-30 (float32 too)."""
    for dtype in ("float32", "float64"):
        with jax.enable_x64(dtype == "float64"):
            p = ng.Params().astype(dtype)
            r = jnp.asarray([1.0], dtype)
            for labile in (True, False):
                lab = jnp.asarray([labile])
                lb, _ = kinetics.log_step_probabilities(kinetics.log_rupture_rate(r, lab, p),
                                                        kinetics.log_reform_rate(r, lab, p),
                                                        p.dt)
                assert np.isfinite(float(lb[0]))
                assert float(lb[0]) + np.log(1e5) < np.log(1e-30)


def _independent_table(n, dtype):
    """n slots on disjoint node pairs (slot s joins nodes 2s, 2s+1), all connected."""
    i = jnp.arange(0, 2 * n, 2, dtype=jnp.int32)
    j = i + 1
    occ = jnp.ones(n, bool)
    inc, sign, ri, rj, _ = incident.incident_lists(i, j, occ, 2 * n, 2)
    return BondTable(i=i, j=j, occupied=occ, weight=jnp.ones(n, dtype), labile=occ, bonded=occ,
                     incident=inc, incident_sign=sign.astype(dtype), rank_i=ri, rank_j=rj)


def _run_kinetics(bonds, r, params, n_steps, impl, key=0, scheme="exact", reform=True,
                  substeps=1):
    key = jax.random.PRNGKey(key)

    def body(b, step):
        u = draws.substep_uniform(key, step, r.shape[0], r.dtype, impl, substeps)
        b, _ = kinetics.kinetics_step(b, r, u, params, inter_valence=2, scheme=scheme,
                                      reform=reform)
        return b, b.connected()

    return jax.lax.scan(body, bonds, jnp.arange(n_steps))


@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("impl", draws.IMPLS)
@pytest.mark.parametrize("scheme", kinetics.SCHEMES)
def test_stationary_connected_fraction(x64, impl, scheme, substeps):
    """At a fixed length where both rates are moderate, the connected fraction -> pi
    (each step's draws its own, or combined from four substeps)."""
    p = ng.Params()
    n = 4000
    r_star = 1.38  # labile: K_r dt and K_f dt both O(1e-2)
    r = jnp.full(n, r_star)
    lab = jnp.ones(n, bool)
    lkr = float(kinetics.log_rupture_rate(r[:1], lab[:1], p)[0])
    lkf = float(kinetics.log_reform_rate(r[:1], lab[:1], p)[0])
    kr, kf = np.exp(lkr), np.exp(lkf)
    assert 1e-3 < kr * p.dt < 0.5 and 1e-3 < kf * p.dt < 0.5
    if scheme == "exact":
        pi = kf / (kr + kf)
    else:  # the published scheme's own stationary law for per-step probabilities
        wr, wf = -np.expm1(-kr * p.dt), -np.expm1(-kf * p.dt)
        pi = wf / (wr + wf)
    relax_steps = 1.0 / ((kr + kf) * p.dt)
    n_steps = int(20 * relax_steps) + 1
    _, conn = _run_kinetics(_independent_table(n, jnp.float64), r, p, n_steps, impl,
                            scheme=scheme, substeps=substeps)
    frac = float(np.mean(np.asarray(conn[-1])))
    se = np.sqrt(pi * (1 - pi) / n)
    assert abs(frac - pi) < 4 * se, (frac, pi, se)


@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("impl", draws.IMPLS)
@pytest.mark.parametrize("reform", [True, False])
def test_break_times_exponential(x64, impl, reform, substeps):
    """Stable bonds (which do not reform) at K_r dt = 1e-3 break at exponential times
    1 - exp(-K_r t) (KS test), with the kinetics' reformation switched on or off, each
    step's draws its own or combined from four substeps."""
    p = ng.Params()
    n = 3000
    target = np.log(1e-3 / p.dt)
    T = (target - 0.5 * np.log(p.kappa_inter) + p.U0_stable) * p.kT / p.r0
    r = jnp.full(n, float(_r_for_tension(np.array([T]), p.kappa_inter)[0]))
    lab = jnp.zeros(n, bool)
    kr = float(np.exp(kinetics.log_rupture_rate(r[:1], lab[:1], p)[0]))
    assert kr * p.dt == pytest.approx(1e-3, rel=1e-6)
    table = _independent_table(n, jnp.float64).replace(labile=lab)
    _, conn = _run_kinetics(table, r, p, 8000, impl, reform=reform, substeps=substeps)
    conn = np.asarray(conn)
    broke = ~conn[-1]
    assert broke.mean() > 0.99
    first = np.argmax(~conn, axis=0)[broke] + 1  # break during step k -> time in ((k-1)dt, k dt]
    jitter = np.random.default_rng(0).random(first.shape)
    t = (first - jitter) * p.dt
    pvalue = stats.kstest(t, stats.expon(scale=1 / kr).cdf).pvalue
    assert pvalue > 1e-3, pvalue


def test_valence_cap_limits_formation(x64):
    """A node with one free valence and three candidates forms at most one bond per step."""
    # node 0 with candidates to nodes 1, 2, 3, all at the rest length (high reform rate)
    i = jnp.array([0, 0, 0], jnp.int32)
    j = jnp.array([1, 2, 3], jnp.int32)
    occ = jnp.ones(3, bool)
    inc, sign, ri, rj, _ = incident.incident_lists(i, j, occ, 4, 4)
    b = BondTable(i=i, j=j, occupied=occ, weight=jnp.zeros(3), labile=occ, bonded=occ,
                  incident=inc, incident_sign=sign, rank_i=ri, rank_j=rj)
    r = jnp.full(3, 1.05)
    p = ng.Params()
    for cap in (1, 2):
        for step in range(20):
            u = draws.uniform(jax.random.PRNGKey(step), 0, 3, jnp.float64)
            new, _ = kinetics.kinetics_step(b, r, u, p, inter_valence=cap)
            assert int(np.sum(np.asarray(new.connected()))) <= cap
        assert int(np.sum(np.asarray(new.connected()))) == cap  # rates are huge: it fills


def test_a_non_finite_rate_sets_its_error_bit_and_events_stay_exact():
    """A slot whose distance is not finite gives the NONFINITE_RATES bit; the event flags
    and the finiteness flags, decoded from one materialised kernel, are the plain
    comparisons u < p and ~isfinite(p) of every slot."""
    from nanogel_jax.state import NONFINITE_RATES

    a = jnp.array([False, True, False, True])
    b = jnp.array([False, False, True, True])
    ea, eb = jax.jit(kinetics.materialise_pair)(a, b)
    np.testing.assert_array_equal(ea, a)
    np.testing.assert_array_equal(eb, b)
    bonds = _independent_table(4, jnp.float32)
    params = ng.Params(kappa_inter=1e3)  # stiff: a strongly stretched bond breaks at once
    u = jnp.array([0.3, 0.6, 0.9, 0.5], jnp.float32)
    r = jnp.array([1.0, 1.2, 1.0, 1.0], jnp.float32)
    new, err = kinetics.kinetics_step(bonds, r, u, params, inter_valence=2)
    p = kinetics.event_probability(r, bonds.connected(), bonds, params, "exact", "published")
    np.testing.assert_array_equal(new.connected(), ~np.asarray(u < p))
    assert int(err) == 0 and bool(np.any(np.asarray(u < p)))
    _, err = kinetics.kinetics_step(bonds, r.at[2].set(jnp.nan), u, params, inter_valence=2)
    assert int(err) == NONFINITE_RATES
