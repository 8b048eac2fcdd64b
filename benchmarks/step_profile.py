"""Where one 12x15 RK4 + kinetics step's time goes, for this checkout and (``--compare``)
other checkouts of the project, measured alternately under the same conditions.

Usage: ``python benchmarks/step_profile.py [--compare PATH ...] [--rounds 2] [--out ...]``

Each checkout is profiled in a fresh interpreter that imports that checkout's package
and its own ``benchmarks/throughput.py`` helpers (so an older checkout is measured by
its own code), on one device with one thread (``JAX_NUM_CPU_DEVICES=1 PJRT_NPROC=1``,
the layout a realisation alone runs fastest on, ``benchmarks/NOTES.md`` 16). The
sample is ``throughput.prepared(12, 15, [0])``: prepared, pulled at V = 5e-4 d/tau for
2000 settling steps. The parts are the ablations of ``throughput.py``'s profile
(process CPU time per step in a ``lax.scan``, best of 7): the whole step, the step
without the refresh trigger, the step without kinetics, four force evaluations and the
floor of their memory pattern; ``run_steps_per_s`` is ``ng.run`` of 2000 steps (wall,
best of 4), and ``kernels_per_step`` the XLA kernels one step launches (counted in a
``jax.profiler`` trace of 200 steps). Checkouts alternate round by round; the parts
are those of the round with the fastest step, ``run_steps_per_s`` the best over
rounds. Nothing is asserted; the figures go to ``benchmarks/results/step_profile.json``.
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
from throughput import machine  # noqa: E402

HERE = Path(__file__).resolve().parent
ONE_THREAD = {"JAX_NUM_CPU_DEVICES": "1", "PJRT_NPROC": "1", "NANOGEL_CPU_DEVICES": "off",
              "NANOGEL_COMPILATION_CACHE": "off"}

PROFILE = """
import glob, gzip, json, os, sys, tempfile
root = {root!r}
sys.path.insert(0, root)
sys.path.insert(0, os.path.join(root, "benchmarks"))
import jax
import nanogel_jax as ng
assert ng.__file__.startswith(root), ng.__file__
import throughput as T
make_step = T.make_step  # where this checkout keeps it

model, params, batch = T.prepared(12, 15, range(1))
one = T.member(batch, 0)
reps, n = 7, 500
full = T.scan_time(model, one, params, n=n, reps=reps)
no_refresh = T.scan_time(model, one, params, every=10**9, n=n, reps=reps)
no_kinetics = T.scan_time(model, one, params, model.replace(kinetics=False), every=10**9,
                          n=n, reps=reps)
force = T.force_eval_time(model, one, params, reps=reps)
floor = T.floor_time(model, one, params, reps=reps)
t_run, _ = T.run_time(model, one, params, 2000, 4)

step = make_step(model)
def body(c, _):
    out = step(c, params, c.step % model.refresh_every == 0)
    return (out[0] if isinstance(out, tuple) else out), None
scan = jax.jit(lambda s: jax.lax.scan(body, s, None, length=200)[0])
jax.block_until_ready(scan(one))
trace = tempfile.mkdtemp()
with jax.profiler.trace(trace):
    jax.block_until_ready(scan(one))
events = json.load(gzip.open(glob.glob(trace + "/**/*.trace.json.gz", recursive=True)[0]))
skip = ("ThunkExecutor", "$", "while", "PjitFunction", "end:", "Wait ", "Threadpool",
        "CommonPjRt", "ParseArguments", "AllocateOutput", "Handle input", "DevicePut",
        "PythonRefManager")
kernels = sum(1 for e in events["traceEvents"]
              if e.get("ph") == "X" and not e["name"].startswith(skip))
print("RESULT" + json.dumps({{
    "step_us": full * 1e6, "forces_us": 4 * force * 1e6,
    "kinetics_us": (no_refresh - no_kinetics) * 1e6,
    "refresh_us": (full - no_refresh) * 1e6,
    "integrator_bookkeeping_us": (no_kinetics - 4 * force) * 1e6,
    "force_eval_us": force * 1e6, "floor_force_eval_us": floor * 1e6,
    "run_steps_per_s": 2000 / t_run, "kernels_per_step": kernels / 200}}))
"""


def profile(root: Path) -> dict:
    env = {**os.environ, **ONE_THREAD}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(PROFILE.format(root=str(root)))],
                          env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"profile of {root} failed:\n{done.stderr[-3000:]}")
    return json.loads(next(line for line in done.stdout.splitlines()
                           if line.startswith("RESULT"))[len("RESULT"):])


def summarise(rounds: list[dict]) -> dict:
    """The round of the fastest step (its parts add up), with the best ``ng.run`` rate."""
    best = dict(min(rounds, key=lambda r: r["step_us"]))
    best["run_steps_per_s"] = max(r["run_steps_per_s"] for r in rounds)
    return best


def checkout_name(root: Path) -> str:
    """The checkout's commit, marked ``+modified`` when its tracked files differ from it."""
    def git(*args):
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                              text=True).stdout.strip()

    commit = git("rev-parse", "--short", "HEAD")
    if not commit:
        return str(root)
    return commit + ("+modified" if git("status", "--porcelain", "--untracked-files=no")
                     else "")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs="*", default=[], type=Path,
                    help="other checkouts of the project to profile alongside this one")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default=HERE / "results" / "step_profile.json")
    ap.add_argument("--note", default="", help="conditions of the run, kept in the JSON")
    args = ap.parse_args()
    roots = [HERE.parent] + [p.resolve() for p in args.compare]
    runs: dict[str, list[dict]] = {str(r): [] for r in roots}
    for _ in range(args.rounds):
        for root in roots:
            runs[str(root)].append(profile(root))
    rows = {}
    for root in roots:
        rounds = runs[str(root)]
        best = summarise(rounds)
        name = checkout_name(root)
        rows[name if name not in rows else str(root)] = {"root": str(root), "best": best,
                                                         "rounds": rounds}
    parts = ("step_us", "forces_us", "kinetics_us", "refresh_us",
             "integrator_bookkeeping_us", "floor_force_eval_us", "run_steps_per_s",
             "kernels_per_step")
    print("| checkout | " + " | ".join(parts) + " |")
    print("|---" * (len(parts) + 1) + "|")
    for name, row in rows.items():
        print(f"| {name} | " + " | ".join(f"{row['best'][k]:.1f}" for k in parts) + " |")
    # the profiled interpreters' layout, not this one's
    result = {"machine": {**machine(), "devices": 1, "cpu_client_threads": "1"},
              "layout": ONE_THREAD, "rows": rows,
              "load_average": os.getloadavg(), "note": args.note}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
