"""Figures for docs/gradients.md: the relaxed estimator against the finite difference of
an ensemble mean, the score estimate of the same derivative, and the growth of pathwise
sensitivities with the horizon. Reported, not asserted. Writes
``benchmarks/results/grad_estimators.json``.

    python benchmarks/grad_estimators.py [relaxed_vs_ensemble] [horizon_growth]
        [horizon_growth_with_events]
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import nanogel_jax as ng
from nanogel_jax.gradients import ensemble_sensitivities, jacobian, value_and_grad


def relaxed_vs_ensemble(B: int = 32, h: float = 0.5):
    """d(mean stress at the last record)/d U0_labile of a pulled 2x3 sample, P = 0.5."""
    prep = ng.make_model(2, 3)
    base = ng.Params(P=0.5)
    states = ng.prepare(prep, ng.stack_states([ng.init_state(prep, s) for s in range(B)]),
                        base, notch=False)
    model = prep.replace(loading="velocity")
    p = base.replace(speed=0.02, U0_labile=80.0)
    n, every = 3000, 300

    def mean_stress(q):
        return ng.run(model, states, q, n, record_every=every,
                      observables=("stress",))[1].records["stress"].mean(axis=0)[-1]

    fd = (mean_stress(p.replace(U0_labile=80.0 + h)) - mean_stress(p.replace(U0_labile=80.0 - h))
          ) / (2 * h)
    _, g, _ = value_and_grad(model, states, p, lambda r: r["stress"][:, -1].mean(),
                             wrt=("U0_labile",), n_steps=n, record_every=every,
                             estimator="relaxed", observables=("stress",))
    est = ensemble_sensitivities(model, states, p, wrt=("U0_labile",), n_steps=n,
                                 record_every=every, observables=("stress",))
    return {"sample": "2x3, P = 0.5, V = 0.02 d/tau, 3000 steps, U0_labile = 80",
            "ensemble_size": B, "fd_step": h,
            "fd_of_ensemble_mean_crn": float(fd),
            "relaxed": float(g["U0_labile"]),
            "score": float(est["grad"]["stress"]["U0_labile"][-1]),
            "score_stderr": float(est["stderr"]["stress"]["U0_labile"][-1])}


def horizon_growth(n: int = 20_000, every: int = 1000):
    """|d positions / d kappa_inter| along a replayed creep run of a prepared 3x5 sample."""
    model = ng.make_model(3, 5, loading="stress")
    p = ng.Params(P=0.5, stress=0.02)
    state = ng.prepare(model, ng.init_state(model, 0), p, notch=False)
    _, traj = ng.run(model, state, p, n, record_events=True)
    recs, jac = jacobian(model, state, p, wrt=("kappa_inter",), n_steps=n, record_every=every,
                         observables=("positions",), events=traj.events)
    norm = np.sqrt(np.sum(jac["positions"]["kappa_inter"] ** 2, axis=(1, 2, 3)))
    return {"sample": "3x5 prepared, P = 0.5, creep at sigma = 0.02, float32",
            "steps": list(range(every, n + 1, every)), "sensitivity_norm": norm.tolist(),
            "events": int(np.sum(traj.events[1:] != traj.events[:-1]))}


def horizon_growth_with_events(n: int = 40_000, every: int = 1000, seeds=(0, 1, 2, 3)):
    """The same along replayed *stretch* runs of prepared 3x5 samples, pulled at
    V = 5e-3 d/tau past fracture, so that bonds break and reform on the way (float64)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    model = ng.make_model(3, 5, loading="velocity")
    p = ng.Params(P=0.5, speed=5e-3)
    rows = []
    for seed in seeds:
        state = ng.prepare(model, ng.init_state(model, seed, dtype="float64"), p, notch=False)
        _, traj = ng.run(model, state, p, n, record_events=True, record_every=every,
                         observables=("strain", "n_total"))
        recs, jac = jacobian(model, state, p, wrt=("kappa_inter",), n_steps=n,
                             record_every=every, observables=("positions",),
                             events=traj.events)
        norm = np.sqrt(np.sum(jac["positions"]["kappa_inter"] ** 2, axis=(1, 2, 3)))
        ev = traj.events
        changes = np.sum(ev[1:] != ev[:-1], axis=1)
        per_record = [int(c) for c in np.add.reduceat(changes, np.arange(0, n - 1, every))]
        rows.append({"seed": seed, "sensitivity_norm": norm.tolist(),
                     "events_per_record": per_record, "events": int(changes.sum()),
                     "strain": np.asarray(traj.records["strain"]).tolist(),
                     "n_total": np.asarray(traj.records["n_total"]).tolist(),
                     "growth_last_over_first": float(norm[-1] / norm[0]),
                     "growth_max_over_first": float(norm.max() / norm[0])})
        r = rows[-1]
        print(f"seed {seed}: {r['events']} events, growth {r['growth_last_over_first']:.3g} "
              f"(max {r['growth_max_over_first']:.3g})", flush=True)
    return {"sample": "3x5 prepared, P = 0.5, stretch at V = 5e-3 d/tau, float64",
            "steps": list(range(every, n + 1, every)), "runs": rows}


if __name__ == "__main__":
    import sys

    path = Path(__file__).parent / "results" / "grad_estimators.json"
    out = json.loads(path.read_text()) if path.exists() else {}
    parts = sys.argv[1:] or ["relaxed_vs_ensemble", "horizon_growth",
                             "horizon_growth_with_events"]
    for name in parts:  # e.g. python benchmarks/grad_estimators.py horizon_growth_with_events
        out[name] = globals()[name]()
        print(name, out[name], flush=True)
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")
