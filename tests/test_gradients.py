"""Gradients through the compiled dynamics: checked against finite differences and
closed forms, never against jax.grad itself."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import capacity, kinetics
from nanogel_jax import observables as obs_lib
from nanogel_jax.bond_updates import relaxed_weights
from nanogel_jax.gradients import ensemble_sensitivities, value_and_grad
from nanogel_jax.state import NEIGHBOUR_OVERFLOW

MECHANICAL = ("kappa", "kappa_inter", "mobility")


def _crossings(r0, recorded, r_cut):
    """Pairs bonded at two consecutive steps that are on different sides of r_cut."""
    r = np.concatenate([np.pad(r0, (0, recorded.shape[1] - len(r0)))[None], recorded])
    both = (r[1:] > 0) & (r[:-1] > 0)
    return int(np.sum(both & ((r[1:] < r_cut) != (r[:-1] < r_cut))))


# The initial bonds are cut at 1.5 on purpose while the forces reach r_c = 2: the
# CutOffWarning saying so is expected.
TWO_CUT_OFFS = pytest.mark.filterwarnings("ignore::nanogel_jax.errors.CutOffWarning")


@pytest.mark.slow  # ~2-4 min on 2 shared cores: two float64 compilations of a 5x10 RK4 step
@TWO_CUT_OFFS
def test_pathwise_matches_central_differences_under_replay(x64):
    """5x10, float64, 2000 RK4 steps with labile bonds breaking and reforming, no
    once-bonded pair crossing r_c (verified): d(final energy)/d(kappa, kappa_inter,
    mobility) against central differences of ng.run replaying the same events."""
    # initial bonds only between pairs closer than 1.5 (the r = 1.0 and 1.3 bonds that
    # survive preparation); forces and kinetics use the default r_c = 2
    model = ng.make_model(5, 10, r_cut=1.5, slot_capacity=768)
    base = ng.Params(P=0.5)
    state = ng.prepare(model, ng.init_state(model, 0, dtype=jnp.float64), base,
                       n_equilibrate=0, notch=False)
    state = capacity.grow(model, state, NEIGHBOUR_OVERFLOW)
    params = base.replace(U0_labile=78.0)  # labile 1.3 bonds break and reform
    n = 2000
    _, traj = ng.run(model, state, params, n, record_every=1, record_events=True,
                     observables=("bonded_pair_length", "energy"))
    ev = traj.events
    assert np.sum(ev[1:] != ev[:-1]) >= 5, "the setting must contain bond events"
    r0 = np.asarray(obs_lib.bonded_pair_length(model, state, params))
    assert _crossings(r0, traj.records["bonded_pair_length"], 2.0) == 0

    value, grads, _ = value_and_grad(model, state, params, lambda r: r["energy"][-1],
                                     wrt=MECHANICAL, n_steps=n, events=ev)
    np.testing.assert_allclose(value, traj.records["energy"][-1], rtol=1e-12)
    for name in MECHANICAL:
        h = 1e-5 * getattr(params, name)
        f = [ng.run(model, state, params.replace(**{name: getattr(params, name) + s * h}), n,
                    observables=("energy",), replay_events=ev)[1].records["energy"][-1]
             for s in (1.0, -1.0)]
        fd = (f[0] - f[1]) / (2 * h)
        assert abs(grads[name] - fd) <= 1e-5 * abs(fd), (name, grads[name], fd)


@TWO_CUT_OFFS
def test_pathwise_small_replay_matches_central_differences(x64):
    """The same check on a 2x3 sample over 300 steps (the default-suite version)."""
    model = ng.make_model(2, 3, r_cut=1.5, slot_capacity=256)
    base = ng.Params(P=0.5)
    state = ng.prepare(model, ng.init_state(model, 0, dtype=jnp.float64), base,
                       n_equilibrate=0, notch=False)
    state = capacity.grow(model, state, NEIGHBOUR_OVERFLOW)
    params = base.replace(U0_labile=76.0)
    n = 300
    _, traj = ng.run(model, state, params, n, record_every=1, record_events=True,
                     observables=("bonded_pair_length",))
    assert np.sum(traj.events[1:] != traj.events[:-1]) >= 1
    r0 = np.asarray(obs_lib.bonded_pair_length(model, state, params))
    assert _crossings(r0, traj.records["bonded_pair_length"], 2.0) == 0
    _, grads, _ = value_and_grad(model, state, params, lambda r: r["energy"][-1],
                                 wrt=MECHANICAL, n_steps=n, events=traj.events,
                                 checkpoint_every=30)
    for name in MECHANICAL:
        h = 1e-5 * getattr(params, name)
        f = [ng.run(model, state, params.replace(**{name: getattr(params, name) + s * h}), n,
                    observables=("energy",), replay_events=traj.events)[1].records["energy"][-1]
             for s in (1.0, -1.0)]
        fd = (f[0] - f[1]) / (2 * h)
        assert abs(grads[name] - fd) <= 1e-5 * abs(fd), (name, grads[name], fd)


def _one_bond(kT, U0, r, n, reform):
    """Relaxed connected probability of one labile bond held at distance r for n steps."""
    bonds = ng.BondTable(
        i=jnp.array([0]), j=jnp.array([1]), occupied=jnp.array([True]),
        weight=jnp.array([1.0]), labile=jnp.array([True]), bonded=jnp.array([True]),
        incident=jnp.zeros((1, 2), jnp.int32), incident_sign=jnp.zeros((1, 2)),
        rank_i=jnp.array([0]), rank_j=jnp.array([0]))
    r = jnp.array([r])

    def survival(kT, U0):
        p = ng.Params(kT=kT, U0_labile=U0)

        def step(w, _):
            return relaxed_weights(bonds.replace(weight=w), r, p, "exact",
                                   "published", reform), None

        w, _ = jax.lax.scan(step, bonds.weight, None, length=n)
        return w[0]

    return survival


def test_relaxed_network_gradient_matches_central_differences(x64):
    """The relaxed (mean-field) estimator on a pulled 2x3 network, every slot of the
    table included (empty ones too): d(sum of squared stresses)/d(kappa_inter, r0, kT)
    finite and equal to central differences of the relaxed value itself."""
    model = ng.make_model(2, 3, loading="velocity")
    params = ng.Params(speed=1e-2, P=0.6).astype(jnp.float64)
    state = ng.prepare(model, ng.init_state(model, 0, jnp.float64), params, n_equilibrate=60)
    wrt = ("kappa_inter", "r0", "kT")

    def loss(records):
        return jnp.sum(records["stress"] ** 2)

    def relaxed(p):  # one loss function: one compilation for every parameter value
        return value_and_grad(model, state, p, loss, wrt=wrt,
                              n_steps=200, record_every=20, observables=("stress",),
                              estimator="relaxed")

    _, grads, _ = relaxed(params)
    for name in wrt:
        assert np.isfinite(grads[name]), name
        h = 1e-4 * getattr(params, name)
        f = [relaxed(params.replace(**{name: getattr(params, name) + s * h}))[0]
             for s in (1.0, -1.0)]
        fd = (f[0] - f[1]) / (2 * h)
        assert abs(grads[name] - fd) <= 1e-5 * abs(fd) + 1e-12, (name, grads[name], fd)


def test_relaxed_single_bond_survival_and_derivatives_exact(x64):
    r"""One bond under constant tension, no reform: S = exp(-K_r t), and
    dS/dkT = S t K_r r0 F / kT^2, dS/dU0 = S t K_r (U0 in units of kT)."""
    r, n, kT, U0 = 1.366, 500, 2.8e-4, 100.0
    params = ng.Params(kT=kT, U0_labile=U0)
    F = float(kinetics.tension(r, params.kappa_inter))
    K = np.sqrt(params.kappa_inter) * np.exp(params.r0 * F / kT - U0)
    t = n * params.dt
    S = np.exp(-K * t)
    assert 0.05 < S < 0.95  # a regime where the answer is neither 0 nor 1
    surv = _one_bond(kT, U0, r, n, reform=False)
    value, (d_kT, d_U0) = jax.value_and_grad(surv, argnums=(0, 1))(kT, U0)
    np.testing.assert_allclose(value, S, rtol=1e-10)
    np.testing.assert_allclose(d_kT, S * t * K * params.r0 * F / kT**2, rtol=1e-8)
    np.testing.assert_allclose(d_U0, S * t * K, rtol=1e-8)


def test_relaxed_single_bond_two_state_law(x64):
    r"""With reform: P(t) = pi + (1 - pi) exp(-(K_r + K_f) t); derivatives against
    central differences of that closed form."""
    r, n = 1.38, 20
    p = ng.Params()

    def closed(kT, U0):
        pp = p.replace(kT=kT, U0_labile=U0)
        kr = np.exp(float(kinetics.log_rupture_rate(r, True, pp)))
        kf = np.exp(float(kinetics.log_reform_rate(r, True, pp)))
        pi = kf / (kr + kf)
        return pi + (1 - pi) * np.exp(-(kr + kf) * n * p.dt)

    kT, U0 = 2.8e-4, 100.0
    assert 0.05 < closed(kT, U0) < 0.95
    surv = _one_bond(kT, U0, r, n, reform=True)
    value, (d_kT, d_U0) = jax.value_and_grad(surv, argnums=(0, 1))(kT, U0)
    np.testing.assert_allclose(value, closed(kT, U0), rtol=1e-10)
    h = 1e-6
    fd_kT = (closed(kT * (1 + h), U0) - closed(kT * (1 - h), U0)) / (2 * h * kT)
    fd_U0 = (closed(kT, U0 + h * U0) - closed(kT, U0 - h * U0)) / (2 * h * U0)
    np.testing.assert_allclose(d_kT, fd_kT, rtol=1e-6)
    np.testing.assert_allclose(d_U0, fd_U0, rtol=1e-6)


def test_score_function_unbiased_on_frozen_bonds(x64):
    r"""Bonds at fixed distances (mobility ~ 0), no reform: each survives with
    exp(-K_s t), so E[n_total] and its derivatives in U0_labile and kT are closed
    forms; the score estimate must agree within 4 standard errors."""
    model = ng.make_model(2, 3, reform=False)
    params = ng.Params(P=0.0, kT=0.02, U0_labile=6.0, mobility=1e-12, dt=0.1)
    one = ng.prepare(model, ng.init_state(model, 0, dtype=jnp.float64), params,
                     n_equilibrate=0, notch=False)
    B, n = 256, 300
    states = ng.stack_states([one.replace(key=jax.random.PRNGKey(1000 + b)) for b in range(B)])
    est = ensemble_sensitivities(model, states, params, wrt=("U0_labile", "kT"), n_steps=n,
                                 observables=("n_total",))
    from nanogel_jax import potentials

    _, r = potentials.slot_vectors(one.positions, one.bonds)
    r = np.asarray(r)[np.asarray(one.bonds.connected())]
    F = np.asarray(kinetics.tension(r, params.kappa_inter))
    K = np.sqrt(params.kappa_inter) * np.exp(params.r0 * F / params.kT - params.U0_labile)
    t = n * params.dt
    S = np.exp(-K * t)
    exact = {"U0_labile": np.sum(S * t * K), "kT": np.sum(S * t * K * params.r0 * F / params.kT**2)}
    assert abs(est["mean"]["n_total"][-1] - S.sum()) < 4 * est["samples"]["n_total"][:, -1].std() \
        / np.sqrt(B)
    for name, value in exact.items():
        g, se = est["grad"]["n_total"][name][-1], est["stderr"]["n_total"][name][-1]
        assert se < 0.25 * abs(value), (name, se, value)  # the check has power
        assert abs(g - value) < 4 * se, (name, g, value, se)


def test_kinetic_parameter_pathwise_says_so():
    model = ng.make_model(2, 3)
    state = ng.init_state(model, 0)
    for name in ("kT", "U0_labile", "U0_stable", "r0", "reform_labile"):
        with pytest.raises(ValueError, match=f"kinetic parameter '{name}'.*relaxed.*score"):
            value_and_grad(model, state, ng.Params(), lambda r: r["energy"][-1], wrt=(name,),
                           n_steps=10, events=np.zeros((10, state.bonds.capacity), bool))


def test_static_field_and_bad_inputs_fail_clearly():
    model = ng.make_model(2, 3)
    state = ng.init_state(model, 0)
    loss = lambda r: r["energy"][-1]  # noqa: E731
    ev = np.zeros((10, state.bonds.capacity), bool)
    with pytest.raises(ValueError, match="'rows'.*static field"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("rows",), n_steps=10, events=ev)
    with pytest.raises(ValueError, match="'integrator'.*static field"):
        value_and_grad(model, state, ng.Params(), loss, wrt="integrator", n_steps=10, events=ev)
    with pytest.raises(ValueError, match="unknown parameter 'kapa'"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("kapa",), n_steps=10, events=ev)
    with pytest.raises(ValueError, match="'P'.*preparation"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("P",), n_steps=10, events=ev)
    with pytest.raises(ValueError, match="record_events=True"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("kappa",), n_steps=10)
    with pytest.raises(ValueError, match=r"events must have shape \(10, 'C'\)"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("kappa",), n_steps=10,
                       events=ev[:5])
    with pytest.raises(ValueError, match="kappa_inter = -1.0 is outside"):
        value_and_grad(model, state, ng.Params(kappa_inter=-1.0), loss, wrt=("kappa",),
                       n_steps=10, events=ev)
    with pytest.raises(ValueError, match="checkpoint_every"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("kappa",), n_steps=10, events=ev,
                       checkpoint_every=3)
    with pytest.raises(ValueError, match="estimator must be one of"):
        value_and_grad(model, state, ng.Params(), loss, wrt=("kappa",), n_steps=10,
                       estimator="magic")
