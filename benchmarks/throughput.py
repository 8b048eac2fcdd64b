"""Throughput of the default model: RK4 steps/s with kinetics, single and batched,
against the numpy baseline in the same run; compile times; where time goes; the floor.

Usage: ``python benchmarks/throughput.py [--quick] [--batches 16 32] [--out ...json]``

Every figure is the minimum over repetitions of the wall time of a compiled call after
its warm-up (the machine is shared; the minimum is the least disturbed run). The
samples are prepared (default preparation) and pulled at V = 5e-4 d/tau (velocity
loading, candidate refresh whenever a node moved more than skin/2), so the kinetics and
the refresh are live.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import numpy_baseline  # noqa: E402

import nanogel_jax as ng  # noqa: E402
from nanogel_jax import incident, potentials, simulate  # noqa: E402
from nanogel_jax.potentials import take  # noqa: E402
from nanogel_jax.step import make_step  # noqa: E402

SPEED = 5e-4


def _cpuinfo() -> dict:
    """The first processor's fields of ``/proc/cpuinfo`` (empty where there is none)."""
    try:
        with open("/proc/cpuinfo") as f:
            lines = f.read().split("\n\n")[0].splitlines()
    except OSError:
        return {}
    return {k.strip(): v.strip() for k, _, v in (line.partition(":") for line in lines)}


def machine() -> dict:
    """What ran a benchmark. A virtual machine's model name ("AMD EPYC") does not tell its
    processor generations apart, so the family, model and stepping are kept too: the same
    code's step time differs between them by more than most changes gain."""
    info = _cpuinfo()
    cpu = info.get("model name", platform.processor())
    generation = "/".join(info.get(k, "?") for k in ("cpu family", "model", "stepping"))
    return {"cpu": cpu, "cpu_family_model_stepping": generation,
            "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "jax": jax.__version__,
            "backend": jax.default_backend(), "numpy": np.__version__,
            "devices": jax.local_device_count(),  # one per core under nanogel_jax.cores
            "cpu_client_threads": os.environ.get("PJRT_NPROC", "one per core")}


def best_of(fn, reps: int, clock=time.perf_counter) -> float:
    """Minimum time of ``fn()`` over ``reps`` calls (after one warm-up call); ``clock``
    ``time.process_time`` (CPU seconds of this process) is what the profile uses, since
    it is least disturbed by other work on a shared machine."""
    fn()
    times = []
    for _ in range(reps):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return min(times)


def prepared(rows, cols, seeds, settle=2000):
    """Prepared batch, pulled for ``settle`` steps so that the slot table has grown to
    the size the run needs (a growth inside a timed call would time a recompilation)."""
    model = ng.make_model(rows, cols, loading="velocity")
    params = ng.Params(speed=SPEED)
    states = [ng.init_state(model, s) for s in seeds]
    batch = ng.prepare(model, ng.stack_states(states), params)
    if settle:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            batch, _ = ng.run(model, batch, params, settle)
    return model, params, batch


def member(batch, k):
    return jax.tree_util.tree_map(lambda x: x[k], batch)


def scan_time(model, state, params, body_model=None, every=1, n=500, reps=5):
    """Seconds per step of ``make_step`` in a ``lax.scan`` (refresh trigger checked every
    ``every`` steps; 1 is the model default)."""
    step = make_step(body_model or model)
    f = jax.jit(lambda s: jax.lax.scan(
        lambda c, _: (step(c, params, c.step % every == 0)[0], None), s, None, length=n)[0])
    return best_of(lambda: jax.block_until_ready(f(state)), reps, time.process_time) / n


def force_eval_time(model, state, params, n=2000, reps=5):
    """Seconds per evaluation of the vector field over the force list the step sums over
    (carry-dependent input, so not hoisted)."""
    forcing = incident.force_table(state.bonds)

    def body(x, _):
        return x + 1e-9 * model.vector_field(0.0, x, (forcing, params)), None

    f = jax.jit(lambda x: jax.lax.scan(body, x, None, length=n)[0])
    return best_of(lambda: jax.block_until_ready(f(state.positions)), reps,
                   time.process_time) / n


def floor_time(model, state, params, n=2000, reps=5):
    """Seconds per force evaluation of the bare pattern: the same gathers of the slot
    ends, one multiply-add of pair arithmetic, and the same per-node sums (incident
    gathers), plus the dense intra shifts; no cut-off, no masks, no potential; over the
    force list the step sums over."""
    b = incident.force_table(state.bonds)
    M = b.incident_capacity

    def body(x, _):
        px, py = potentials.perimeter_components(x)
        dx = take(px, b.j) - take(px, b.i)
        dy = take(py, b.j) - take(py, b.i)
        g = dx * dx + dy * dy - 1.0
        pad = jnp.zeros(1, x.dtype)
        gx, gy = jnp.concatenate([g * dx, pad]), jnp.concatenate([g * dy, pad])
        fx = sum(b.incident_sign[m] * take(gx, b.incident[m]) for m in range(M))
        fy = sum(b.incident_sign[m] * take(gy, b.incident[m]) for m in range(M))
        spoke, ring = potentials.intra_vectors(x)
        fi = spoke + jnp.roll(ring, 1, axis=1) - ring
        f_inter = jnp.stack([fx, fy], -1).reshape(x.shape[0], 6, 2)
        f = jnp.concatenate([-jnp.sum(spoke, 1, keepdims=True), fi + f_inter], axis=1)
        return x + 1e-9 * f, None

    f = jax.jit(lambda x: jax.lax.scan(body, x, None, length=n)[0])
    return best_of(lambda: jax.block_until_ready(f(state.positions)), reps,
                   time.process_time) / n


def run_time(model, state, params, n_steps, reps):
    """Seconds of ``ng.run`` for ``n_steps`` (nothing recorded); returns (time, compile)."""
    t0 = time.perf_counter()
    jax.block_until_ready(ng.run(model, state, params, n_steps)[0].positions)
    first = time.perf_counter() - t0
    t = best_of(lambda: jax.block_until_ready(ng.run(model, state, params, n_steps)[0]
                                              .positions), reps)
    return t, first - t


def numpy_time(model, state, params, n_steps):
    sim = numpy_baseline.from_state(model, state, params)
    numpy_baseline.run(sim, 5)
    t0 = time.perf_counter()
    numpy_baseline.run(sim, n_steps)
    return (time.perf_counter() - t0) / n_steps


def check_baseline(model, state, params) -> float:
    """Largest |F_numpy - F_jax| over the nodes (the baseline computes the same model)."""
    sim = numpy_baseline.from_state(model, state, params)
    f_np = numpy_baseline.forces(sim, sim.x)
    f_jax = np.asarray(potentials.network_forces(state.positions, state.bonds, params))
    return float(np.max(np.abs(f_np - f_jax.reshape(-1, 2))))


def stretch_compile_time(rows, cols):
    """Trace + compile of the stretch scene's chunk (batched, all its observables)."""
    from nanogel_jax.scenes import stretch

    model, params, batch = prepared(rows, cols, range(2), settle=0)
    cfg = stretch.Stretch(speed=SPEED, units="intra")
    rec = cfg.record_every(model, params)
    fn = simulate._chunk_fn(model, rec * cfg.chunk_records, rec, stretch.RECORDED, False,
                            False, True, simulate._params_axes(params), None)
    t0, c0 = time.perf_counter(), time.process_time()
    fn.lower(batch, params, jnp.int32(0), None).compile()
    return time.perf_counter() - t0, time.process_time() - c0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repetitions")
    ap.add_argument("--batches", type=int, nargs="+", default=[16, 32],
                    help="batch sizes of the batched rows")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "throughput.json"))
    args = ap.parse_args()
    reps = 2 if args.quick else 4
    n_single, n_batch, n_numpy = (300, 100, 20) if args.quick else (2000, 400, 100)
    batches = sorted(args.batches)
    rows_out = []
    profile = {}
    for rows, cols in ((5, 10), (10, 10), (12, 15)):
        model, params, batch = prepared(rows, cols, range(batches[-1]))
        single = member(batch, 0)
        t1, compile1 = run_time(model, single, params, n_single, reps)
        batched = []
        for B in batches:
            tb, _ = run_time(model, jax.tree_util.tree_map(lambda x, B=B: x[:B], batch), params,
                             n_batch, reps)
            batched.append({"batch": B, "sample_steps_per_s": B * n_batch / tb,
                            "over_single": (B * n_batch / tb) / (n_single / t1)})
        t_np = numpy_time(model, single, params, n_numpy)
        row = {
            "sample": f"{rows}x{cols}", "nodes": model.topology.n_nodes,
            "slots": int(single.bonds.capacity),
            "bonds": int(np.sum(np.asarray(single.bonds.connected()))),
            "single_steps_per_s": n_single / t1,
            "batched": batched,
            "numpy_steps_per_s": 1.0 / t_np,
            "speedup_vs_numpy": (n_single / t1) * t_np,
            "compile_step_s": compile1,  # first call minus a steady call (wall)
            "force_max_abs_diff_numpy": check_baseline(model, single, params),
        }
        rows_out.append(row)
        per_b = ", ".join(f"{b['sample_steps_per_s']:.0f} (B={b['batch']})" for b in batched)
        print(f"{row['sample']:>6}: jax {row['single_steps_per_s']:8.0f} steps/s, batched "
              f"{per_b} sample-steps/s, numpy "
              f"{row['numpy_steps_per_s']:6.0f} steps/s, ratio {row['speedup_vs_numpy']:.1f}x,"
              f" compile {compile1:.1f} s", flush=True)
        if (rows, cols) == (12, 15):
            n = 200 if args.quick else 500
            full = scan_time(model, single, params, n=n, reps=reps)
            no_refresh = scan_time(model, single, params, every=10**9, n=n, reps=reps)
            no_kin = scan_time(model, single, params, model.replace(kinetics=False),
                               every=10**9, n=n, reps=reps)
            force = force_eval_time(model, single, params, reps=reps)
            floor = floor_time(model, single, params, reps=reps)
            stages = 4
            profile = {
                "step_us": full * 1e6,
                "forces_us": stages * force * 1e6,
                "kinetics_us": (no_refresh - no_kin) * 1e6,
                "refresh_us_per_step": (full - no_refresh) * 1e6,
                "integrator_bookkeeping_us": (no_kin - stages * force) * 1e6,
                "force_eval_us": force * 1e6,
                "force_evals_per_s": 1.0 / force,
                "floor_force_eval_us": floor * 1e6,
                "floor_fraction_force": floor / force,
                "floor_fraction_step": stages * floor / full,
                "lammps_one_core_force_evals_per_s": 43000.0,
            }
    compile_scene, compile_scene_cpu = stretch_compile_time(12, 15)
    out = {"machine": machine(), "speed": SPEED, "rows": rows_out, "profile_12x15": profile,
           "compile_stretch_scene_12x15_s": compile_scene,
           "compile_stretch_scene_12x15_cpu_s": compile_scene_cpu,
           "load_average": os.getloadavg(),
           "steps": {"single": n_single, "batched": n_batch, "numpy": n_numpy},
           "repetitions": reps}
    p = profile
    head = "".join(f" batched per-sample (B = {B}) | / single |" for B in batches)
    print(f"\n| sample | JAX steps/s |{head} numpy steps/s | JAX/numpy | step compile (s) |")
    print("|---" * (5 + 2 * len(batches)) + "|")
    for r in rows_out:
        cells = "".join(f" {b['sample_steps_per_s']:.0f} | {b['over_single']:.2f} |"
                        for b in r["batched"])
        print(f"| {r['sample']} | {r['single_steps_per_s']:.0f} |{cells} "
              f"{r['numpy_steps_per_s']:.0f} | {r['speedup_vs_numpy']:.1f} | "
              f"{r['compile_step_s']:.1f} |")
    print(f"\nstretch scene (12x15, batched, all observables) trace+compile: "
          f"{compile_scene:.1f} s wall, {compile_scene_cpu:.1f} s CPU (load average "
          f"{os.getloadavg()[0]:.1f})")
    print(f"12x15 step {p['step_us']:.0f} us = forces {p['forces_us']:.0f} + kinetics "
          f"{p['kinetics_us']:.0f} + refresh {p['refresh_us_per_step']:.0f} + integrator/"
          f"bookkeeping {p['integrator_bookkeeping_us']:.0f}")
    print(f"force evaluation {p['force_eval_us']:.1f} us ({p['force_evals_per_s']:.0f}/s; "
          f"LAMMPS one core ~43000/s); floor {p['floor_force_eval_us']:.1f} us: achieved "
          f"{100 * p['floor_fraction_force']:.0f}% of the floor per force evaluation, "
          f"{100 * p['floor_fraction_step']:.0f}% per whole step")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
