"""Recovery of known parameters by the optax fits (small versions of the documented fits)."""

import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax.gradients import tune


def relaxed_sample(rows, cols):
    """A sample with frozen bonds (kinetics off) relaxed from its lattice, ready to pull."""
    free = ng.make_model(rows, cols, kinetics=False, r_cut=1.5)
    state = ng.init_state(free, 0, dtype=jnp.float64)
    state, _ = ng.run(free, state, ng.Params(), 2000)
    state = state.replace(step=state.step * 0, reference=state.positions)
    return free.replace(loading="velocity"), state


@pytest.mark.slow  # ~1-2 min on 2 shared cores: a float64 RK4 gradient compile + 20 fits
def test_deterministic_recovery_from_30_percent(x64):
    model, state = relaxed_sample(3, 4)
    truth = ng.Params(speed=0.05)
    n, every = 400, 20
    _, traj = ng.run(model, state, truth, n, record_every=every, observables=("stress",))
    objective = tune.curve_objective(model, state, traj.records["stress"],
                                     wrt=("kappa_inter", "mobility"), n_steps=n,
                                     record_every=every)
    start = truth.replace(kappa_inter=1.3 * truth.kappa_inter, mobility=0.7 * truth.mobility)
    lines = []
    res = tune.fit(objective, start, ("kappa_inter", "mobility"), n_iter=40, report=lines.append)
    assert len(lines) == len(res.history) and "loss" in lines[0]
    assert res.history[-1]["loss"] < 1e-3 * res.history[0]["loss"]
    for name in ("kappa_inter", "mobility"):
        got, want = getattr(res.params, name), getattr(truth, name)
        assert abs(got - want) < 0.01 * want, (name, got, want)


def test_fit_rejects_bad_transforms():
    with pytest.raises(ValueError, match="transform of 'kT' must be one of"):
        tune.fit(lambda p: (0.0, {}), ng.Params(), ("kT",), transforms={"kT": "exp"})
    with pytest.raises(ValueError, match="start value of U0_labile = -1.0 must be > 0"):
        tune.fit(lambda p: (0.0, {}), ng.Params(U0_labile=-1.0), ("U0_labile",),
                 transforms={"U0_labile": "log"})


@pytest.mark.slow  # ~4 min on 2 shared cores: 20 ensemble runs of 32 realisations
def test_stochastic_recovery_within_three_standard_errors():
    """Ensemble-mean stress-strain of a 2x3 sample (P = 0.5, stable bonds hold it
    together) from U0_labile = 80, fitted from a 15% perturbed start by score-function
    gradients; the result must lie within 3 of its own standard errors."""
    prep = ng.make_model(2, 3)
    base = ng.Params(P=0.5)

    def states(seeds):
        return ng.prepare(prep, ng.stack_states([ng.init_state(prep, s) for s in seeds]), base,
                          notch=False)

    model = prep.replace(loading="velocity")
    truth = base.replace(speed=0.02, U0_labile=80.0)
    n, every = 3000, 300
    target = ng.run(model, states(range(100, 132)), truth, n, record_every=every,
                    observables=("stress",))[1].records["stress"]
    res = tune.fit_ensemble_curve(model, states(range(32)), truth.replace(U0_labile=92.0),
                                  target, wrt=("U0_labile",), n_steps=n, record_every=every,
                                  n_iter=20, transforms={"U0_labile": "log"}, report=None)
    se = res.stderr["U0_labile"]
    print(f"U0_labile fitted {res.params.U0_labile:.3f} +- {se:.3f} (true 80, start 92)")
    assert 0 < se < 0.1 * 80.0  # an informative fit
    assert abs(res.params.U0_labile - 80.0) < 3 * se, (res.params.U0_labile, se)


def test_tune_cli_rejects_static_field_and_missing_target(capsys, tmp_path):
    from nanogel_jax.cli import main

    assert main(["tune", "--rows", "2", "--cols", "3", "--fit", "rows", "--truth",
                 "kappa_inter=0.2", "--out", str(tmp_path / "a")]) == 2
    assert "'rows'" in capsys.readouterr().err
    assert main(["tune", "--rows", "2", "--cols", "3", "--out", str(tmp_path / "b")]) == 2
    assert "exactly one of --target" in capsys.readouterr().err


def test_yield_fracture_loss_reads_a_known_curve_and_has_the_finite_difference_gradient(x64):
    """A triangle: stress rises to 1 at strain 0.3, falls to 0 at 0.5, stays 0 to 1."""
    import jax

    strain = jnp.linspace(0.0, 1.0, 1001)
    curve = jnp.interp(strain, jnp.array([0.0, 0.3, 0.5, 1.0]), jnp.array([0.0, 1.0, 0.0, 0.0]))
    # The soft maximum lies within log(K)/beta above the maximum (K = 1001 records), and
    # the stress falls below 5% of it at strain ~0.49, plus a logistic tail of at most
    # 0.5 * sigmoid(-0.05 beta) over the unloaded half: the smoothing bounds the misfit.
    for sharpness in (50.0, 500.0):
        beta = sharpness  # max |curve| = 1
        bound = (np.log(1001) / beta) ** 2 + (
            (0.5 / (1 + np.exp(0.05 * beta)) + 0.002 + 2 / beta) / 0.49) ** 2
        near = tune.yield_fracture_loss(curve, strain, 1.0, 0.49, sharpness=sharpness)
        assert float(near) < bound
    assert bound < 5e-4  # the sharper loss reads the curve to ~1%
    assert float(tune.yield_fracture_loss(curve, strain, 0.5, 0.49, sharpness=500.0)
                 ) == pytest.approx(1.0, abs=0.05)
    assert float(tune.yield_fracture_loss(curve, strain, 1.0, 0.98, sharpness=500.0)
                 ) == pytest.approx(0.25, abs=0.01)
    # the gradient with respect to the curve against central differences, on a curve
    # without ties (a running maximum over tied values has no derivative)
    curve = jnp.interp(strain, jnp.array([0.0, 0.3, 0.5, 1.0]),
                       jnp.array([0.0, 1.0, 0.0, -0.1]))
    target = (0.9, 0.45)
    f = lambda c: tune.yield_fracture_loss(c, strain, *target)  # noqa: E731
    g = np.asarray(jax.grad(f)(curve))
    direction = np.random.default_rng(0).normal(size=curve.shape) * 1e-2
    h = 1e-5
    fd = (float(f(curve + h * direction)) - float(f(curve - h * direction))) / (2 * h)
    assert np.dot(g, direction) == pytest.approx(fd, rel=1e-6)
