"""What the scene commands deliver against what the compiled engine can: sample-steps/s of
``nanogel stretch``, ``nanogel weibull`` and ``nanogel rate-sweep`` (preparation, records,
fracture detection, run folder and all) and of ``ng.run`` on the same prepared batch, in
one run on the same sample, batch and precision, with their ratio and the number of XLA
programs each command compiled.

Usage: ``python benchmarks/scenes.py [--rows 8 --cols 10 --seeds 8] [--out ...json]``

* engine: ``ng.run`` of a prepared batch of ``--seeds`` realisations under velocity
  loading, recording the stretch's observables at the stretch's record interval, timed
  after its warm-up (the best of three), i.e. what a scene could deliver at most.
* a scene: the command in-process (``nanogel_jax.cli.main``, ``--no-progress``) over two
  points of its sweep (two P, two stresses, two speeds), each point ``--seeds``
  realisations; its sample-steps count the preparation's and the loading's steps of
  every realisation that ran (a stretch stops when all of a batch have fractured, so
  its steps are read from the records). Each command runs cold once, the first time in
  the process, compiling its programs (``compiles`` counts them), and warm three times,
  the same command again finding them compiled (an equal model shares them,
  ``nanogel_jax/cache.py``), as every later command of a session or notebook does;
  the best warm run is counted, as the engine's best of three.

The ratio delivered/engine is the share of the engine a user gets, warm (and cold).
Nothing here is asserted; the figures are written to ``benchmarks/results/scenes.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from nanogel_jax import cores  # noqa: E402

# the command line's CPU layout, before an import starts JAX's backend (jax-md's does)
cores.use_cpu_cores()
from throughput import machine  # noqa: E402

import nanogel_jax as ng  # noqa: E402
from nanogel_jax.cli import main  # noqa: E402
from nanogel_jax.scenes.prepare import default_equilibration_steps  # noqa: E402
from nanogel_jax.scenes.stretch import RECORDED, Stretch  # noqa: E402

WARM_RUNS = 3  # warm runs of each command, the best counted (the engine: best of three)


class Compiles:
    """Counts the XLA programs compiled while it is active."""

    def __init__(self):
        self.n, self.on = 0, False
        jax.monitoring.register_event_duration_secs_listener(self._event)

    def _event(self, event, duration, **kwargs):
        if self.on and event == "/jax/core/compile/backend_compile_duration":
            self.n += 1

    def __enter__(self):
        self.n, self.on = 0, True
        return self

    def __exit__(self, *exc):
        self.on = False


def engine(rows, cols, seeds, speed, record_every, n_steps) -> dict:
    """Sample-steps/s of ``ng.run`` on a prepared batch (best of three after warm-up)."""
    model = ng.make_model(rows, cols, loading="velocity")
    params = ng.Params(P=0.8, speed=speed)
    state = ng.prepare(model, ng.stack_states([ng.init_state(model, s) for s in
                                              range(seeds)]), params)

    def go():
        out, traj = ng.run(model, state, params, n_steps, record_every=record_every,
                           observables=RECORDED)
        jax.block_until_ready(out.positions)

    go()
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        go()
        best = min(best, time.perf_counter() - t)
    return {"wall_s": best, "sample_steps": seeds * n_steps,
            "sample_steps_per_s": seeds * n_steps / best}


def scene(argv, counter, warm_runs: int = WARM_RUNS) -> tuple[float, float, dict, int]:
    """``(cold wall s, warm wall s, result.json, compiles of the cold run)`` of a command
    run once cold and ``warm_runs`` times warm, each time into a fresh folder; the warm
    figure is the best of those runs, as the engine's is the best of three."""
    cold, result, n = _once(argv, counter)
    warm = min(_once(argv, counter)[0] for _ in range(warm_runs))
    return cold, warm, result, n


def _once(argv, counter) -> tuple[float, dict, int]:
    with tempfile.TemporaryDirectory() as tmp:
        with counter:
            t = time.perf_counter()
            code = main([*argv, "--out", str(Path(tmp) / "run"), "--no-progress"])
            wall = time.perf_counter() - t
        if code:
            raise SystemExit(f"{' '.join(argv)} failed ({code})")
        result = json.loads((Path(tmp) / "run" / "result.json").read_text())
    return wall, result, counter.n


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=8)
    ap.add_argument("--cols", type=int, default=10)
    ap.add_argument("--seeds", type=int, default=8, help="realisations per sweep point")
    ap.add_argument("--speed", type=float, default=2e-3,
                    help="pulling speed, d/tau_bond (the stretch and the engine)")
    ap.add_argument("--max-strain", type=float, default=0.05)
    ap.add_argument("--horizon", type=int, default=3000, help="steps under constant stress")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "scenes.json"))
    args = ap.parse_args(argv)

    sample = ["--rows", str(args.rows), "--cols", str(args.cols), "--seeds", str(args.seeds)]
    pull = ["--max-strain", str(args.max_strain)]
    model = ng.make_model(args.rows, args.cols, loading="velocity")
    params = ng.Params()
    config = Stretch(speed=args.speed, units="bond", max_strain=args.max_strain)
    speed = config.model_speed(params)
    rec = config.record_every(model, params)
    n_eq = default_equilibration_steps(model)
    counter = Compiles()

    rows = {}
    base = engine(args.rows, args.cols, args.seeds, speed, rec,
                  config.max_steps(model, params))
    rows["engine (ng.run)"] = {**base, "compiles": None}

    cold, wall, r, n = scene(["stretch", *sample, *pull, "--P", "0.8", "--P", "1.0", "--speed",
                        str(args.speed)], counter)
    steps = sum(args.seeds * (n_eq + len(s["strain"]) * r["record_every_steps"])
                for s in r["per_P"].values())
    rows["stretch (2 P)"] = {"wall_s": wall, "cold_wall_s": cold, "sample_steps": steps,
                             "compiles": n}

    cold, wall, r, n = scene(["weibull", *sample, "--P", "0.8", "--stress", "0.6", "--stress",
                        "0.66", "--horizon", str(args.horizon)], counter)
    rows["weibull (2 stresses)"] = {"wall_s": wall, "cold_wall_s": cold, "compiles": n,
                                    "sample_steps": 2 * args.seeds * (n_eq + args.horizon)}

    speeds = (args.speed, 2 * args.speed)
    cold, wall, r, n = scene(["rate-sweep", *sample, *pull, "--P", "0.8",
                        *[w for v in speeds for w in ("--speed", str(v))]], counter)
    steps = sum(args.seeds * (n_eq + dataclasses.replace(config, speed=v).max_steps(
        model, params)) for v in speeds)
    rows["rate-sweep (2 speeds)"] = {"wall_s": wall, "cold_wall_s": cold, "compiles": n,
                                     "sample_steps": steps,
                                     "note": "steps counted to max_strain (an upper "
                                     "bound: a speed stops when all fractured)"}

    for row in rows.values():
        row["sample_steps_per_s"] = row["sample_steps"] / row["wall_s"]
        row["ratio_to_engine"] = row["sample_steps_per_s"] / base["sample_steps_per_s"]
        if "cold_wall_s" in row:
            row["cold_ratio_to_engine"] = (row["sample_steps"] / row["cold_wall_s"]
                                           / base["sample_steps_per_s"])
    print(f"{args.rows}x{args.cols}, {args.seeds} realisations per point, RK4 dt = "
          f"{float(params.dt):g} float32, V = {args.speed:g} d/tau_bond, load "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'':24s} {'warm s':>8s} {'sample-steps':>13s} {'per s':>9s} {'/ engine':>9s}"
          f" {'cold s':>8s} {'/ engine':>9s} {'compiles':>9s}")
    for name, row in rows.items():
        cold = (f"{row['cold_wall_s']:8.1f} {row['cold_ratio_to_engine']:9.2f}"
                if "cold_wall_s" in row else f"{'':8s} {'':9s}")
        print(f"{name:24s} {row['wall_s']:8.1f} {row['sample_steps']:13d} "
              f"{row['sample_steps_per_s']:9.0f} {row['ratio_to_engine']:9.2f} {cold} "
              f"{'' if row['compiles'] is None else row['compiles']:>9}")
    out = {"machine": machine(), "load_1min": os.getloadavg()[0],
           "sample": f"{args.rows}x{args.cols}", "seeds_per_point": args.seeds,
           "integrator": "rk4", "dt": float(params.dt), "precision": "float32",
           "speed_d_per_tau_bond": args.speed, "max_strain": args.max_strain,
           "horizon": args.horizon, "preparation_steps": n_eq, "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
