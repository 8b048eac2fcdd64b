"""Speed against accuracy: integrator x time step x precision.

Usage: ``python benchmarks/speed_accuracy.py [--quick]`` (about 15 minutes on 2 cores).

* cost: wall seconds per simulated tau of one 5x10 realisation with kinetics on
  (default model, velocity loading at V = 5e-4 d/tau, prepared sample), steady state;
* (a) deterministic error: 5x10 prepared sample, kinetics off, pulled at V = 2e-3 d/tau
  for 25 tau; error = max over the records of |sigma - sigma_ref| / max |sigma_ref|
  (engineering stress, 50 records) against float64 RK4 at dt = 1e-3. Pass: <= 1%.
  A run that blows up (NonFiniteError) is reported unstable;
* (b) statistical equivalence: 5x10 ensemble with kinetics on, pulled at V = 1e-2 d/tau
  (faster than the scenes, so that it fits the budget) to fracture; the mean fracture
  strain of each configuration against the default (RK4, dt = 0.01, float32), paired by
  seed (the same realisations and draws); pass when the 95% confidence interval of the
  relative difference of the means lies inside +-5%.

Writes ``benchmarks/results/speed_accuracy.json`` and ``pareto.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import nanogel_jax as ng
from nanogel_jax.scenes import stretch

OUT = os.path.join(os.path.dirname(__file__), "results")
INTEGRATORS = ("euler", "heun", "rk4")
DTS = (0.005, 0.01, 0.02, 0.04)
DTYPES = ("float32", "float64")
DEFAULT = ("rk4", 0.01, "float32")


_PREPARED = {}


def prepared(rows, cols, seeds, dtype, speed):
    """The sample prepared once in float64 (default model), then cast to ``dtype``, so
    that every configuration starts from the same network and only the dynamics differ.
    Call inside ``jax.enable_x64(dtype == "float64")``."""
    key = (rows, cols, tuple(seeds))
    model = ng.make_model(rows, cols, loading="velocity")
    if key not in _PREPARED:
        with jax.enable_x64(True):
            p64 = ng.Params(speed=speed).astype("float64")
            batch = ng.stack_states([ng.init_state(model, s, "float64") for s in seeds])
            _PREPARED[key] = jax.tree_util.tree_map(np.asarray, ng.prepare(model, batch, p64))

    def cast(x):
        return jnp.asarray(x, dtype) if np.issubdtype(x.dtype, np.floating) else jnp.asarray(x)

    batch = jax.tree_util.tree_map(cast, _PREPARED[key])
    return model, ng.Params(speed=speed).astype(dtype), batch


def cost_per_tau(integrator, dt, dtype, n_steps):
    with jax.enable_x64(dtype == "float64"):
        model, params, batch = prepared(5, 10, [0], dtype, 5e-4)
        model = model.replace(integrator=integrator)
        params = params.replace(dt=jnp.asarray(dt, dtype))
        st = jax.tree_util.tree_map(lambda x: x[0], batch)
        jax.block_until_ready(ng.run(model, st, params, n_steps)[0].positions)
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(ng.run(model, st, params, n_steps)[0].positions)
            best = min(best, time.perf_counter() - t0)
    return best / (n_steps * dt)


def stress_curve(integrator, dt, dtype, horizon=25.0, n_records=50):
    """Stress records of the deterministic stretch, or None if it blew up."""
    with jax.enable_x64(dtype == "float64"):
        model, params, batch = prepared(5, 10, [0], dtype, 2e-3)
        model = model.replace(kinetics=False, integrator=integrator)
        params = params.replace(dt=jnp.asarray(dt, dtype))
        st = jax.tree_util.tree_map(lambda x: x[0], batch)
        n = int(round(horizon / dt))
        n -= n % n_records
        try:
            _, tr = ng.run(model, st, params, n, record_every=n // n_records,
                           observables=("stress",))
        except ng.NonFiniteError:
            return None
    return np.asarray(tr.records["stress"], float)


def largest_stable_dt(integrator, horizon=40.0, lo=0.01, hi=1.0, iters=10):
    """Bisection for the largest dt at which the 5x10 deterministic stretch (kinetics
    off, float64, default stiffness) runs ``horizon`` tau without blowing up and with
    positions within 0.5 Delta of RK4 at dt = 1e-3 (a bounded oscillation is unstable
    too, not only an overflow)."""
    with jax.enable_x64(True):
        model, params, batch = prepared(5, 10, [0], "float64", 2e-3)
        st = jax.tree_util.tree_map(lambda x: x[0], batch)
        m = model.replace(kinetics=False)
        ref, _ = ng.run(m, st, params.replace(dt=1e-3), int(horizon / 1e-3))

        def stable(dt):
            try:
                out, _ = ng.run(m.replace(integrator=integrator), st, params.replace(dt=dt),
                                max(1, int(round(horizon / dt))))
            except ng.NonFiniteError:
                return False
            return float(np.max(np.abs(np.asarray(out.positions - ref.positions)))) < 0.5

        for _ in range(iters):  # geometric bisection between a stable lo and unstable hi
            mid = float(np.sqrt(lo * hi))
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo, hi


def fracture_strains(integrator, dt, dtype, seeds, speed):
    with jax.enable_x64(dtype == "float64"):
        model, params, batch = prepared(5, 10, seeds, dtype, speed)
        model = model.replace(integrator=integrator)
        params = params.replace(dt=jnp.asarray(dt, dtype))
        t0 = time.perf_counter()
        try:
            _, rec, _ = stretch.run_stretch(
                model, batch, params.replace(speed=0.0),
                stretch.Stretch(speed=speed, units="intra"), snapshot_member=None)
        except ng.NonFiniteError:
            return None, time.perf_counter() - t0
    return np.asarray(rec["fracture_strain"], float), time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--ensemble", type=int, default=16)
    ap.add_argument("--stability-only", action="store_true",
                    help="only the largest stable dt per integrator, merged into the JSON")
    args = ap.parse_args()
    if args.stability_only:
        path = os.path.join(OUT, "speed_accuracy.json")
        with open(path) as f:
            data = json.load(f)
        data["largest_stable_dt"] = {}
        for integ in INTEGRATORS:
            lo, hi = largest_stable_dt(integ)
            data["largest_stable_dt"][integ] = {"stable": lo, "unstable": hi}
            print(f"{integ}: largest stable dt in [{lo:.4f}, {hi:.4f})", flush=True)
        with open(path, "w") as f:
            json.dump(data, f, indent=2)
        return
    n_cost = 200 if args.quick else 1000
    speed_b = 1e-2
    seeds = list(range(args.ensemble))

    ref = stress_curve("rk4", 1e-3, "float64")
    scale = np.max(np.abs(ref))
    rows = []
    for integ in INTEGRATORS:
        for dt in DTS:
            for dtype in DTYPES:
                curve = stress_curve(integ, dt, dtype)
                err = None if curve is None else float(np.max(np.abs(curve - ref)) / scale)
                cost = cost_per_tau(integ, dt, dtype, n_cost) if curve is not None else None
                rows.append({"integrator": integ, "dt": dt, "dtype": dtype,
                             "stable": curve is not None, "error_a": err,
                             "cost_s_per_tau": cost})
                shown = err if err is None else f"{err:.2e}"
                print(f"{integ:5s} dt={dt:<6g} {dtype}: error {shown}"
                      f"  cost {cost if cost is None else f'{cost * 1e3:.2f} ms/tau'}", flush=True)
    default = next(r for r in rows if (r["integrator"], r["dt"], r["dtype"]) == DEFAULT)

    # (b) on the default and every cheaper configuration that passes (a)
    eps_ref, t_ref = fracture_strains(*DEFAULT, seeds, speed_b)
    ok_ref = np.isfinite(eps_ref)
    default.update(eps_b_mean=float(np.mean(eps_ref[ok_ref])), ensemble=len(seeds),
                   ensemble_wall_s=t_ref)
    candidates = [r for r in rows if r["stable"] and r["error_a"] <= 0.01
                  and r["cost_s_per_tau"] < default["cost_s_per_tau"] and r is not default]
    if args.quick:
        candidates = candidates[:2]
    for r in sorted(candidates, key=lambda r: r["cost_s_per_tau"]):
        eps, wall = fracture_strains(r["integrator"], r["dt"], r["dtype"], seeds, speed_b)
        r["ensemble"], r["ensemble_wall_s"] = len(seeds), wall
        if eps is None:
            r["pass_b"] = False
            continue
        ok = np.isfinite(eps) & ok_ref
        rel = eps[ok] / np.mean(eps_ref[ok]) - eps_ref[ok] / np.mean(eps_ref[ok])
        diff = float(np.mean(rel))
        half = float(1.96 * np.std(rel, ddof=1) / np.sqrt(ok.sum()))
        r.update(eps_b_mean=float(np.mean(eps[ok])), rel_diff_b=diff, ci95_b=[diff - half,
                 diff + half], n_paired=int(ok.sum()),
                 pass_b=bool(diff - half > -0.05 and diff + half < 0.05))
        print(f"(b) {r['integrator']} dt={r['dt']} {r['dtype']}: mean eps_b {r['eps_b_mean']:.4f}"
              f" vs {default['eps_b_mean']:.4f}, rel diff {diff:+.3f} CI95 [{diff - half:+.3f},"
              f" {diff + half:+.3f}] -> {'pass' if r['pass_b'] else 'fail'}", flush=True)
    passing = [r for r in candidates if r.get("pass_b")]
    best = min(passing, key=lambda r: r["cost_s_per_tau"]) if passing else default
    summary = {"recommended": {k: best[k] for k in ("integrator", "dt", "dtype")},
               "speedup_over_default": default["cost_s_per_tau"] / best["cost_s_per_tau"],
               "error_a": best["error_a"], "default": {k: default[k] for k in
                                                       ("integrator", "dt", "dtype")}}
    print("\n| integrator | dt | precision | error (a) | ms per tau | (b) rel. diff [95% CI] |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        b = (f"{r['rel_diff_b']:+.3f} [{r['ci95_b'][0]:+.3f}, {r['ci95_b'][1]:+.3f}]"
             if "rel_diff_b" in r else ("reference" if r is default else ""))
        e = "unstable" if not r["stable"] else f"{r['error_a']:.1e}"
        c = "" if r["cost_s_per_tau"] is None else f"{r['cost_s_per_tau'] * 1e3:.2f}"
        print(f"| {r['integrator']} | {r['dt']:g} | {r['dtype']} | {e} | {c} | {b} |")
    print(f"\nrecommended: {summary['recommended']}, {summary['speedup_over_default']:.2f}x "
          f"faster than the default, error (a) {summary['error_a']:.1e}")
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, "speed_accuracy.json"), "w") as f:
        json.dump({"rows": rows, "summary": summary, "reference_a": "rk4 dt=1e-3 float64",
                   "a": {"sample": "5x10", "speed": 2e-3, "horizon_tau": 25.0},
                   "b": {"sample": "5x10", "speed": speed_b, "ensemble": len(seeds)},
                   "cost": {"sample": "5x10", "speed": 5e-4, "steps": n_cost}}, f, indent=2)
    plot(rows, best)


def plot(rows, best):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    markers = {"euler": "o", "heun": "s", "rk4": "^"}
    for r in rows:
        if not r["stable"]:
            continue
        ax.scatter(r["cost_s_per_tau"] * 1e3, max(r["error_a"], 1e-9),
                   marker=markers[r["integrator"]],
                   facecolors="none" if r["dtype"] == "float64" else f"C{DTS.index(r['dt'])}",
                   edgecolors=f"C{DTS.index(r['dt'])}")
    pts = sorted((r["cost_s_per_tau"] * 1e3, max(r["error_a"], 1e-9)) for r in rows if r["stable"])
    front, low = [], np.inf
    for c, e in pts:
        if e < low:
            front.append((c, e))
            low = e
    ax.plot(*zip(*front, strict=True), "k--", lw=0.8, label="Pareto front")
    ax.axhline(0.01, color="grey", lw=0.6)
    ax.scatter(best["cost_s_per_tau"] * 1e3, max(best["error_a"], 1e-9), s=200,
               facecolors="none", edgecolors="red", label="recommended")
    for integ, m in markers.items():
        ax.scatter([], [], marker=m, color="k", label=integ)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("cost: ms wall per simulated tau (5x10, kinetics on)")
    ax.set_ylabel("error (a): max |stress - ref| / max |ref|")
    ax.set_title("colour: dt 0.005/0.01/0.02/0.04; filled float32, open float64", fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, "pareto.png"), dpi=120)


if __name__ == "__main__":
    main()
