import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import potentials


def _relaxation(integrator, dt, T=0.8):
    """Deterministic relaxation (kinetics off) of a perturbed 3x4 sample to time T."""
    model = ng.make_model(3, 4, kinetics=False, integrator=integrator)
    state = ng.init_state(model, 0, dtype=jnp.float64)
    rng = np.random.default_rng(7)
    state = state.replace(positions=state.positions + 0.08 * rng.standard_normal(
        state.positions.shape))
    n = int(round(T / dt))
    out, _ = ng.run(model, state, ng.Params(dt=dt), n)
    return state, out


@pytest.mark.parametrize("integrator,order", [("rk4", 4), ("heun", 2), ("euler", 1)])
def test_order_of_convergence(x64, integrator, order):
    start, ref = _relaxation("rk4", 0.8 / 1024)
    dts = [0.8 / 16, 0.8 / 32, 0.8 / 64] if order > 1 else [0.8 / 64, 0.8 / 128, 0.8 / 256]
    errors = []
    for dt in dts:
        _, out = _relaxation(integrator, dt)
        errors.append(float(jnp.max(jnp.abs(out.positions - ref.positions))))
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.25, (errors, slope)
    # the relaxation stayed clear of the cut-off: no force-bearing pair crossed r_c
    b = start.bonds
    bearing = np.asarray(b.occupied & b.bonded)
    r0 = np.asarray(potentials.slot_vectors(start.positions, b)[1])[bearing]
    r1 = np.asarray(potentials.slot_vectors(ref.positions, b)[1])[bearing]
    np.testing.assert_array_equal(r0 < 2.0, r1 < 2.0)


def test_unknown_integrator():
    with pytest.raises(ValueError, match="integrator must be one of"):
        ng.make_model(2, 2, integrator="leapfrog")


@pytest.mark.parametrize("name, taylor_terms", [("euler", 2), ("heun", 3), ("rk4", 5)])
def test_one_step_on_a_linear_mode_is_the_stability_polynomial(x64, name, taylor_terms):
    """``init`` then ``step`` on :math:`\\dot y = -\\lambda y` multiply y by the method's
    stability polynomial :math:`R(z) = \\sum_{k<p+1} z^k/k!`, :math:`z = -\\lambda\\Delta t`
    (written out here, not taken from the integrator); and :math:`|R(-c)| = 1` at the
    integrator's real-axis limit ``STABILITY`` c, below 1 just inside it."""
    import math

    from nanogel_jax import integrators

    solver = integrators.get(name)
    lam = 3.0

    def field(t, y, args):
        return {"a": -lam * y["a"], "b": -lam * y["b"]}

    y0 = {"a": jnp.asarray([1.0, -2.0]), "b": jnp.asarray(0.5)}

    def R(z):
        return sum(z ** k / math.factorial(k) for k in range(taylor_terms))

    for dt in (0.01, 0.2, 0.5):
        y1 = solver.step(field, 0.0, y0, None, dt, solver.init(field, 0.0, y0, None))
        for k in y0:
            np.testing.assert_allclose(y1[k], R(-lam * dt) * y0[k], rtol=1e-13)
    c = solver.STABILITY
    assert abs(abs(R(-c)) - 1.0) < 1e-12 and abs(R(-0.99 * c)) < 1.0
    assert solver.ORDER == taylor_terms - 1
