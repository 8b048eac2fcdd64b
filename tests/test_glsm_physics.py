"""gLSM physics: rest state, rigid motions, forces vs energy, relaxation and creep limits."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from nanogel_jax.glsm import scenes
from nanogel_jax.glsm.dynamics import initial_state, make_vector_field, simulate
from nanogel_jax.glsm.energy import ENERGY_FORMS, explicit_forces, make_forces, total_energy
from nanogel_jax.glsm.geometry import gamma, gather
from nanogel_jax.glsm.params import GelParams

P = GelParams()


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield


def _hexagon():
    b = scenes.body("hexagon", "bulk")
    return b, jnp.asarray(scenes.HEXAGON_X, b.geom.two_A0.dtype)


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("dtype_tol", [("float64", 1e-11), ("float32", 2e-5)])
def test_default_forces_vanish_at_rest(dtype_tol):
    name, tol = dtype_tol
    with jax.enable_x64(name == "float64"):
        b, X = _hexagon()
        y = initial_state(b, P)
        f = make_forces("stress_free")(X, y.theta, y.phi, b.geom, P)
        scale = float(P.c0 * P.H0)  # force scale c0 * Delta * H0
        assert f.dtype == jnp.dtype(name)
        assert float(jnp.max(jnp.abs(f))) < tol * scale
        # the printed form is not stress-free there: stress (c0 + c0*) I
        g = make_forces("printed")(X, y.theta, y.phi, b.geom, P)
        assert float(jnp.max(jnp.abs(g))) > 0.1 * scale


def test_rigid_motion_no_force_memory_unchanged(x64):
    b, X = _hexagon()
    vf = make_vector_field(b, scenes.Loading("none"), "stress_free")
    y0 = initial_state(b, P)
    x = X @ jnp.asarray(_rotation(0.7)).T + jnp.array([3.0, -2.0])
    f = make_forces("stress_free")(x, y0.theta, y0.phi, b.geom, P)
    assert float(jnp.max(jnp.abs(f))) < 1e-10 * P.c0
    rates = vf(0.0, initial_state(b, P, np.asarray(x)), P)
    assert float(jnp.max(jnp.abs(rates.theta))) < 1e-9
    assert float(jnp.max(jnp.abs(rates.phi))) < 1e-12
    # a run from the rigidly moved state, translating at constant velocity: nothing deforms
    v = jnp.broadcast_to(jnp.array([0.3, -0.1]), x.shape)
    y = initial_state(b, P, np.asarray(x)).__class__(x=x, v=v, theta=y0.theta, phi=y0.phi)
    run = simulate(b, scenes.Loading("none"), P, 400, 100, y0=y)
    t_end = run.times[-1]
    np.testing.assert_allclose(run.states.x[-1], x + v * t_end, atol=1e-11)
    np.testing.assert_allclose(run.states.theta[-1], y0.theta, atol=1e-11)
    np.testing.assert_allclose(run.states.phi[-1], y0.phi, atol=1e-13)


@pytest.mark.parametrize("form", ENERGY_FORMS)
def test_forces_are_minus_energy_gradient_finite_differences(x64, form):
    b, X = _hexagon()
    rng = np.random.default_rng(0)
    x = X + 0.08 * rng.standard_normal(X.shape)
    x_past = X + 0.08 * rng.standard_normal(X.shape)  # memory of an earlier configuration
    theta = gamma(gather(x_past, b.geom))
    phi = jnp.asarray(0.05 * rng.standard_normal(6))
    p = P.replace(lambda_perp=0.9)
    f = make_forces(form)(x, theta, phi, b.geom, p)
    np.testing.assert_allclose(f, explicit_forces(x, theta, phi, b.geom, p, form),
                               rtol=1e-12, atol=1e-10)
    h = 1e-6
    fd = np.zeros(X.shape)
    for i in range(X.shape[0]):
        for k in range(2):
            e = jnp.zeros(X.shape).at[i, k].set(h)
            plus = total_energy(x + e, theta, phi, b.geom, p, form)
            minus = total_energy(x - e, theta, phi, b.geom, p, form)
            fd[i, k] = -(plus - minus) / (2 * h)
    np.testing.assert_allclose(f, fd, rtol=1e-6, atol=1e-6 * float(P.c0))


@pytest.mark.parametrize("integrator", ["rk4", "verlet"])
def test_small_shear_relaxes_from_c0_plus_c0star_to_c0(x64, integrator):
    eps = 1e-3
    r = scenes.relaxation("shear", P, held_strain=eps, t_end=8.0, integrator=integrator)
    geometric = P.H0 * (np.sqrt(3) / 4) / (np.sqrt(3) / 2) * eps  # H0 A0 eps / h
    modulus = r["force"] / geometric
    assert modulus[0] == pytest.approx(P.c0 + P.c0_star, rel=0.02)
    assert r["force_relaxed"] / geometric == pytest.approx(P.c0, rel=0.02)
    analytic = P.c0 + P.c0_star * np.exp(-r["t"] / P.tau_R)
    assert np.max(np.abs(modulus - analytic) / analytic) < 0.02
    assert r["tau_fit_over_tau_R"] == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("mode", scenes.MODES)
def test_held_strain_matches_exact_force(dtype, mode):
    with jax.enable_x64(dtype == "float64"):
        r = scenes.relaxation(mode, P)
    tol = 1e-5 if dtype == "float32" else 1e-9
    assert r["max_relative_error"] < tol
    assert r["tau_fit_over_tau_R"] == pytest.approx(1.0, rel=1e-3)


def test_shear_relaxes_markedly_more_than_bulk(x64):
    shear = scenes.relaxation("shear", P)["relaxed_fraction"]
    bulk = scenes.relaxation("bulk", P)["relaxed_fraction"]
    # small strain: c0*/(c0 + c0*) = 0.5 in shear, c0*/(c0 + c0* + K) = 1/6 in bulk
    assert shear == pytest.approx(0.5, rel=1e-3)
    assert bulk < 0.25
    assert shear > 2.0 * bulk


@pytest.mark.parametrize("mode", scenes.MODES)
def test_element_creep_approaches_relaxed_equilibrium(mode):
    r = scenes.creep("element", mode, P, t_end=300.0, n_records=600)
    eq, s = r["strain_relaxed"], r["strain"]
    last = s[-60:]  # the last 30 tau_R
    assert abs(last.mean() - eq) < 0.01 * abs(eq)
    assert (last.max() - last.min()) < 0.02 * abs(eq)
    # under constant force the strain builds up: the first sample lies far from it
    assert abs(s[1]) < 0.5 * abs(eq)
    # the memory makes the long-time strain exceed the glassy one: c0 + c0* -> c0
    assert abs(eq) > abs(r["strain_glassy"]) * 1.1


def _retardation_time(r):
    """Creep function (eps - eps_g)/(eps_inf - eps_g) = 1 - exp(-t/tau_ret): fitted tau_ret."""
    phi = (r["strain"] - r["strain_glassy"]) / (r["strain_relaxed"] - r["strain_glassy"])
    t = r["t_over_tau_R"]
    w = (t > 0.5) & (t < 4.0)
    return -1.0 / np.polyfit(t[w], np.log(1.0 - phi[w]), 1)[0]


@pytest.mark.parametrize("mode", scenes.MODES)
def test_hexagon_creep_has_element_shape(mode):
    # creep resolved: tau_R well above the inertial period, nodes damped by zeta
    p = P.replace(tau_R=10.0, zeta=2.0, dt=0.01)
    el = scenes.creep("element", mode, p, t_end=6.0, n_records=120)
    hx = scenes.creep("hexagon", mode, p, t_end=6.0, n_records=120)
    # standard linear solid: tau_ret = tau_R * (relaxed + relaxing) / relaxed modulus
    sls = {"shear": (P.c0 + P.c0_star) / P.c0,
           "bulk": (P.c0 + P.c0_star + P.K) / (P.c0 + P.K)}[mode]
    t_el, t_hx = _retardation_time(el), _retardation_time(hx)
    assert t_hx == pytest.approx(t_el, rel=0.05)
    assert t_el == pytest.approx(sls, rel=0.05)
    ratio_el = el["strain_relaxed"] / el["strain_glassy"]
    ratio_hx = hx["strain_relaxed"] / hx["strain_glassy"]
    assert ratio_hx == pytest.approx(ratio_el, rel=0.1)


def test_verlet_and_rk4_agree_on_creep(x64):
    a = scenes.creep("element", "bulk", P, t_end=20.0, n_records=40, integrator="rk4")
    b = scenes.creep("element", "bulk", P, t_end=20.0, n_records=40, integrator="verlet")
    np.testing.assert_allclose(a["strain"], b["strain"], rtol=0, atol=1e-4 * a["strain_relaxed"])
