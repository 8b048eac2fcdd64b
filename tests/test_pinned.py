"""The numbers of a fixed-seed stretch, constant-stress run, rate sweep and gradient,
pinned bit for bit (float64) in tests/data/pinned_numbers.json, so that a restructuring
of the code that claims to change no result is checked against the numbers the engine
gave before it.

The pins are rewritten only on purpose: after a change of the model itself, or after an
engine change whose only effect is the rounding of some float (XLA contracts
multiply-adds into fused ones as its kernels fall; every event-derived number, the
fracture strains, bond counts and outcomes, must then stay equal, and the commit names
the numbers that moved): ``python tests/test_pinned.py --write``.
"""

import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import nanogel_jax as ng
from nanogel_jax.scenes.creep import Creep, run_creep
from nanogel_jax.scenes.rate_sweep import run_rate
from nanogel_jax.scenes.stretch import Stretch, run_stretch

PINS = Path(__file__).parent / "data" / "pinned_numbers.json"
SEEDS = (0, 1)


def _batch(model, params):
    state = ng.stack_states([ng.init_state(model, s, jnp.float64) for s in SEEDS])
    return ng.prepare(model, state, params, n_equilibrate=60)


def numbers() -> dict:
    """Every pinned number, computed now (float64; 3x4 samples, default model)."""
    out = {}
    model = ng.make_model(3, 4, loading="velocity")
    params = ng.Params(P=0.8).astype(jnp.float64)
    # every member pulled until all have fractured: the records past a fracture too
    _, rec, _ = run_stretch(model, _batch(model, params), params,
                            Stretch(speed=5e-3, units="intra", max_strain=0.2,
                                    keep_fractured=True), snapshot_member=None)
    out["stretch"] = {k: np.asarray(rec[k]).tolist() for k in
                      ("fracture_strain", "stress", "drag_stress", "n_stable", "n_labile")}

    model = ng.make_model(3, 4, loading="stress")
    params = ng.Params(P=0.8, stress=0.15).astype(jnp.float64)  # breaks one of the two
    res = run_creep(model, _batch(model, params), params, Creep(horizon=3000))
    out["constant_stress"] = {k: np.asarray(res[k]).tolist()
                              for k in ("broken", "fracture_step", "fracture_time")}

    model = ng.make_model(3, 4, loading="velocity")
    out["rate_sweep"] = {}
    for V in (1e-2,):  # one speed point of a sweep (each speed compiles its own pull)
        params = ng.Params(P=jnp.asarray([0.8, 1.0])).astype(jnp.float64)
        r = run_rate(model, _batch(model, params), params,
                     Stretch(speed=V, units="intra", max_strain=0.2))
        out["rate_sweep"][f"{V:g}"] = {k: np.asarray(v).tolist() for k, v in r.items()}

    from nanogel_jax.gradients import value_and_grad

    out["gradient"] = {}
    for estimator, kinetics, wrt in (("pathwise", False, ("kappa_inter", "kappa")),
                                     ("relaxed", True, ("r0", "kappa_inter"))):
        model = ng.make_model(2, 3, loading="velocity", kinetics=kinetics)
        params = ng.Params(speed=1e-2).astype(jnp.float64)
        state = ng.init_state(model, 0, jnp.float64)
        value, grads, _ = value_and_grad(
            model, state, params, lambda r: jnp.sum(r["stress"] ** 2), wrt=wrt, n_steps=400,
            record_every=40, observables=("stress",), estimator=estimator)
        out["gradient"][estimator] = {"value": float(value),
                                      **{k: float(v) for k, v in grads.items()}}

    from nanogel_jax.gradients import ensemble_sensitivities

    # the score-function estimate over three realisations (both a kinetic and a
    # mechanical parameter, so the distances' gradient is kept)
    model = ng.make_model(2, 3, loading="velocity")
    params = ng.Params(P=0.8, speed=1e-2).astype(jnp.float64)
    states = ng.stack_states([ng.init_state(model, s, jnp.float64) for s in (0, 1, 2)])
    sens = ensemble_sensitivities(model, states, params, wrt=("kT", "kappa_inter"),
                                  n_steps=400, record_every=100, observables=("stress",))
    out["gradient"]["score"] = {
        "mean": np.asarray(sens["mean"]["stress"]).tolist(),
        **{k: np.asarray(v).tolist() for k, v in sens["grad"]["stress"].items()},
        **{f"stderr_{k}": np.asarray(v).tolist() for k, v in sens["stderr"]["stress"].items()}}
    return out


def _assert_same(now, pinned, where="pins"):
    if isinstance(pinned, dict):
        assert set(now) == set(pinned), where
        for k in pinned:
            _assert_same(now[k], pinned[k], f"{where}/{k}")
    else:
        np.testing.assert_array_equal(np.asarray(now, float), np.asarray(pinned, float),
                                      err_msg=where)


def test_the_pinned_numbers_are_reproduced_bit_for_bit(x64):
    _assert_same(json.loads(json.dumps(numbers())), json.loads(PINS.read_text()))


def test_a_pull_whose_fractured_members_leave_it_keeps_the_pinned_numbers(x64):
    """The default pull, in which a member leaves once its fracture is confirmed, gives
    the pinned stretch's fracture strains and every pinned record up to each member's
    confirmation, bit for bit."""
    pinned = json.loads(PINS.read_text())["stretch"]
    model = ng.make_model(3, 4, loading="velocity")
    params = ng.Params(P=0.8).astype(jnp.float64)
    _, rec, _ = run_stretch(model, _batch(model, params), params,
                            Stretch(speed=5e-3, units="intra", max_strain=0.2),
                            snapshot_member=None)
    np.testing.assert_array_equal(rec["fracture_strain"], pinned["fracture_strain"])
    for name in ("stress", "drag_stress", "n_stable", "n_labile"):
        for m, n in enumerate(rec["pulled_records"]):
            np.testing.assert_array_equal(rec[name][m, :n], np.asarray(pinned[name])[m, :n],
                                          f"{name} of member {m}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_pinned.py --write")
    jax.config.update("jax_enable_x64", True)
    PINS.write_text(json.dumps(numbers(), indent=1) + "\n")
    print(f"wrote {PINS}")
