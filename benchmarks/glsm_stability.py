"""Largest stable time step of each gLSM integrator over K/c0 and tau_R.

Body: the free hexagonal particle (six elements), unloaded, started at rest in its
undeformed relaxed state with small random nodal velocities (amplitude 1e-3 Delta/T0,
zero net momentum), default energy form, reference c0 = c0* = rho0 = 100 otherwise.
A step dt counts as stable when a run of STEPS steps ends with no error code (no
non-finite quantity, no J <= 0) and its largest speed is at most GROWTH times the
initial one (the exact dynamics dissipate, so growth means instability). The largest
stable dt is the largest grid value below which every grid value is stable; the grid
is log-spaced with ratio RATIO, which is the resolution of the figures.

Run: python benchmarks/glsm_stability.py  (prints a table, writes
benchmarks/results/glsm_stability.json).
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from nanogel_jax.glsm import scenes
from nanogel_jax.glsm.dynamics import INTEGRATOR_NAMES, initial_state, make_simulator
from nanogel_jax.glsm.params import GelParams
from nanogel_jax.glsm.state import GelState
from nanogel_jax.io import versions, write_json

K_OVER_C0 = (1.0, 10.0, 100.0, 1000.0)
TAU_R = (1e-3, 1e-1, 1e1, 1e3)
DT_GRID = np.logspace(-5, 0, 61)
RATIO = float(DT_GRID[1] / DT_GRID[0])
STEPS = 2000
GROWTH = 10.0
OUT = Path(__file__).parent / "results" / "glsm_stability.json"


def largest_stable(stable: np.ndarray) -> float | None:
    """Largest grid dt with every smaller grid dt stable (None if the first fails)."""
    bad = np.flatnonzero(~stable)
    last = (bad[0] if bad.size else len(stable)) - 1
    return float(DT_GRID[last]) if last >= 0 else None


def main() -> dict:
    base = GelParams()
    body = scenes.body("hexagon", "bulk")
    rng = np.random.default_rng(0)
    v0 = 1e-3 * rng.standard_normal((body.n_nodes, 2))
    v0 -= v0.mean(axis=0)
    y0 = initial_state(body, base)
    y0 = GelState(x=y0.x, v=jnp.asarray(v0, y0.x.dtype), theta=y0.theta, phi=y0.phi)
    speed0 = float(np.abs(v0).max())
    kk, tt, dd = np.meshgrid(K_OVER_C0, TAU_R, DT_GRID, indexing="ij")
    batch = GelParams(
        **{
            **{f: np.full(kk.size, getattr(base, f), np.float32) for f in
               ("c0", "c0_star", "lambda_perp", "rho0", "H0", "zeta")},
            "K": (kk.ravel() * base.c0).astype(np.float32),
            "tau_R": tt.ravel().astype(np.float32),
            "load": np.zeros(kk.size, np.float32),
            "dt": dd.ravel().astype(np.float32),
        }
    )
    table, timing = {}, {}
    for name in INTEGRATOR_NAMES:
        run = make_simulator(body, scenes.Loading("none"), "stress_free", name, 1, STEPS)
        start = time.perf_counter()
        states, status = jax.vmap(run, in_axes=(0, None))(batch, y0)
        code = np.asarray(status.code)
        speed = np.abs(np.asarray(states.v[:, -1])).max(axis=(1, 2))
        timing[name] = time.perf_counter() - start
        stable = ((code == 0) & (speed <= GROWTH * speed0)).reshape(kk.shape)
        table[name] = {
            f"K/c0={k:g}": {f"tau_R={t:g}": largest_stable(stable[i, j])
                            for j, t in enumerate(TAU_R)}
            for i, k in enumerate(K_OVER_C0)
        }
    result = {
        "benchmark": "glsm_stability",
        "body": "free hexagon (6 elements), unloaded, random initial velocities 1e-3",
        "energy_form": "stress_free",
        "criterion": f"no error code and max speed <= {GROWTH} x initial after {STEPS} steps",
        "dt_grid": {"min": float(DT_GRID[0]), "max": float(DT_GRID[-1]),
                    "points": len(DT_GRID), "ratio": RATIO},
        "params": {"c0": base.c0, "c0_star": base.c0_star, "rho0": base.rho0,
                   "H0": base.H0, "lambda_perp": base.lambda_perp, "zeta": base.zeta},
        "dtype": str(y0.x.dtype),
        "largest_stable_dt": table,
        "wall_s_per_integrator": timing,
        "versions": versions(),
    }
    write_json(OUT, result)
    for name in INTEGRATOR_NAMES:
        print(f"\n{name}: largest stable dt (T0 units), rows K/c0, columns tau_R")
        print("K/c0 \\ tau_R " + "".join(f"{t:>11g}" for t in TAU_R))
        for k in K_OVER_C0:
            row = table[name][f"K/c0={k:g}"]
            cells = [row[f"tau_R={t:g}"] for t in TAU_R]
            print(f"{k:>12g} " + "".join(f"{c:>11.3g}" if c else f"{'<1e-5':>11}" for c in cells))
    print(f"\nwrote {OUT}")
    return result


if __name__ == "__main__":
    main()
