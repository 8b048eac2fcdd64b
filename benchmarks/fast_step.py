"""The batched step of the `fast` preset at constant stress, for this checkout and
(``--compare``) other checkouts of the project, measured alternately under the same
conditions.

Usage: ``python benchmarks/fast_step.py [--compare PATH ...] [--stress 0.3 0.72]
[--rounds 2] [--out ...]``

The step the constant-stress design (``benchmarks/designs.py
constant-stress-fast-prepared``) runs: a batch of 32 12x15 realisations, P = 0.8, under
``--preset fast`` (explicit Euler, dt = 0.02, float32, the draws of two default steps),
prepared with the preset itself (500 steps) and loaded for 200 steps before timing.
Each checkout runs in a fresh interpreter that imports that checkout's package, on one
device with one thread (``JAX_NUM_CPU_DEVICES=1 PJRT_NPROC=1``), for each stress:
``ng.run`` of 500 steps (process CPU time per step, best of 3 after a warm-up), the
same without the candidate refresh (``refresh_every`` beyond the run: what the refresh
costs, the dynamics otherwise the same) and without kinetics (neither refresh nor
kinetics). At sigma = 0.3 the samples creep; at 0.72 they fracture within the timed
steps, so their members refresh almost every step. Checkouts alternate round by round;
the figures are those of the round with the fastest step. Nothing is asserted; the figures go to
``benchmarks/results/fast_step.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from step_profile import ONE_THREAD, checkout_name  # noqa: E402
from throughput import machine  # noqa: E402

HERE = Path(__file__).resolve().parent
BATCH = 32

PROFILE = """
import json, sys, time, warnings
root = {root!r}
sys.path.insert(0, root)
import jax, jax.numpy as jnp
import nanogel_jax as ng
assert ng.__file__.startswith(root), ng.__file__

model = ng.make_model(12, 15, loading="stress")
model, params = ng.with_preset("fast", model, ng.Params(stress={stress!r}, P=0.8))
batch = ng.stack_states([ng.init_state(model, s, jnp.float32) for s in range({batch})])
batch = ng.prepare(model, batch, params, n_equilibrate=500)
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    batch, _ = ng.run(model, batch, params, 200)

def per_step(m, n=500, reps=3):
    jax.block_until_ready(ng.run(m, batch, params, n)[0].positions)
    times = []
    for _ in range(reps):
        t0 = time.process_time()
        jax.block_until_ready(ng.run(m, batch, params, n)[0].positions)
        times.append(time.process_time() - t0)
    return min(times) / n

full = per_step(model)
no_refresh = per_step(model.replace(refresh_every=10**9))
no_kinetics = per_step(model.replace(kinetics=False))
print("RESULT" + json.dumps({{
    "step_us": full * 1e6, "refresh_us": (full - no_refresh) * 1e6,
    "kinetics_us": (no_refresh - no_kinetics) * 1e6, "motion_us": no_kinetics * 1e6,
    "sample_steps_per_s": {batch} / full}}))
"""


def profile(root: Path, stress: float) -> dict:
    env = {**os.environ, **ONE_THREAD}
    code = textwrap.dedent(PROFILE.format(root=str(root), stress=stress, batch=BATCH))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True)
    if done.returncode != 0:
        raise RuntimeError(f"profile of {root} failed:\n{done.stderr[-3000:]}")
    return json.loads(next(line for line in done.stdout.splitlines()
                           if line.startswith("RESULT"))[len("RESULT"):])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs="*", default=[], type=Path,
                    help="other checkouts of the project to measure alongside this one")
    ap.add_argument("--stress", nargs="+", type=float, default=[0.3, 0.72])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default=HERE / "results" / "fast_step.json")
    ap.add_argument("--note", default="", help="conditions of the run, kept in the JSON")
    args = ap.parse_args()
    roots = [HERE.parent] + [p.resolve() for p in args.compare]
    runs = {(str(r), s): [] for r in roots for s in args.stress}
    for _ in range(args.rounds):
        for s in args.stress:
            for root in roots:
                runs[(str(root), s)].append(profile(root, s))
    parts = ("step_us", "refresh_us", "kinetics_us", "motion_us", "sample_steps_per_s")
    rows = {}
    print("| checkout | stress | " + " | ".join(parts) + " |")
    print("|---" * (len(parts) + 2) + "|")
    for root in roots:
        name = checkout_name(root)
        name = name if name not in rows else str(root)
        rows[name] = {"root": str(root), "by_stress": {}}
        for s in args.stress:
            rounds = runs[(str(root), s)]
            best = min(rounds, key=lambda r: r["step_us"])  # its parts add up
            rows[name]["by_stress"][f"{s:g}"] = {"best": best, "rounds": rounds}
            print(f"| {name} | {s:g} | " + " | ".join(f"{best[k]:.0f}" for k in parts) + " |")
    result = {"machine": {**machine(), "devices": 1, "cpu_client_threads": "1"},
              "layout": ONE_THREAD, "batch": BATCH, "preset": "fast", "rows": rows,
              "load_average": os.getloadavg(), "note": args.note}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
