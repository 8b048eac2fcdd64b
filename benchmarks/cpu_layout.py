"""What the CPU layout of the ``nanogel`` command (one device per core,
``nanogel_jax.cores``) gains over JAX's default (one device, a thread per core), in one
run: the engine's 12x15 RK4 steps/s single and batched, and (``--commands``) whole
commands. A third layout, one device with one thread (``JAX_NUM_CPU_DEVICES=1
PJRT_NPROC=1``, set by hand), is what a single realisation alone runs fastest on.

Usage: ``python benchmarks/cpu_layout.py [--rounds 4] [--commands] [--quick] [--out ...]``

Every figure comes from a fresh interpreter started with one layout or another
(``NANOGEL_CPU_DEVICES=off`` for JAX's), the layouts alternating round by round so
that all see the same load on a shared machine; the engine figures are the best of
several compiled calls (after a warm-up) on one prepared 12x15 sample pulled at
V = 5e-4 d/tau (``throughput.prepared``); a command's figure is its wall time with the
persistent compilation cache off (both layouts compile everything). The final positions
of both layouts are compared bit for bit. Nothing here is asserted; the figures are
written to ``benchmarks/results/cpu_layout.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from compile_cache import timed  # noqa: E402
from throughput import machine  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
LAYOUTS = {"jax": {"NANOGEL_CPU_DEVICES": "off"}, "cores": {},
           "one-thread": {"JAX_NUM_CPU_DEVICES": "1", "PJRT_NPROC": "1"}}
COMMAND_LAYOUTS = ("jax", "cores")

PREPARE = """
import sys, numpy as np, jax
sys.path.insert(0, {here!r})
import throughput
_, _, batch = throughput.prepared(12, 15, range(2))
np.savez({path!r}, *[np.asarray(x) for x in jax.tree_util.tree_leaves(batch)])
"""

ENGINE = """
import json, sys, time
import numpy as np
import nanogel_jax as ng
ng.use_cpu_cores()  # as the command line; the environment may leave the layout as it is
import jax
sys.path.insert(0, {here!r})
import throughput
model = ng.make_model(12, 15, loading="velocity")
params = ng.Params(speed=throughput.SPEED)
like = ng.stack_states([ng.init_state(model, s) for s in range(2)])
with np.load({path!r}) as f:
    leaves = [f[f"arr_{{i}}"] for i in range(len(f.files))]
one = ng.member(jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like), leaves), 0)
out = {{"devices": jax.local_device_count()}}
for name, state, n, B in (("single", one, {n_single}, 1),
                          ("batch32", ng.stack_states([one] * 32), {n_batch}, 32)):
    t = throughput.best_of(lambda: jax.block_until_ready(
        ng.run(model, state, params, n)[0].positions), {reps})
    out[name] = B * n / t
    final = np.asarray(ng.run(model, state, params, n)[0].positions)
    np.save({path!r} + f".{{name}}.{layout}.npy", final)
print("RESULT" + json.dumps(out))
"""


def layout_env(layout: str) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PJRT_NPROC", "NPROC", "JAX_NUM_CPU_DEVICES", "NANOGEL_CPU_DEVICES")}
    env["NANOGEL_COMPILATION_CACHE"] = "off"
    return {**env, **LAYOUTS[layout]}


def child(code: str, layout: str) -> str:
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)],
                          env=layout_env(layout), capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"child ({layout}) failed:\n{done.stdout[-2000:]}{done.stderr[-3000:]}")
    return done.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=4, help="alternations of the layouts")
    ap.add_argument("--commands", action="store_true",
                    help="also time two whole commands (about 6 minutes a round)")
    ap.add_argument("--quick", action="store_true", help="fewer steps")
    ap.add_argument("--out", default=str(Path(HERE) / "results" / "cpu_layout.json"))
    args = ap.parse_args(argv)
    n_single, n_batch, reps = (300, 100, 2) if args.quick else (2000, 400, 4)
    commands = {} if not args.commands else {
        "stretch 12x15, 2 P x 8 seeds, V = 1e-2, to strain 0.02": [
            "stretch", "--rows", "12", "--cols", "15", "--seeds", "8", "--P", "0.8",
            "--P", "1.0", "--speed", "1e-2", "--max-strain", "0.02"],
        "weibull 12x15, 2 stresses x 8 seeds, 3000 steps": [
            "weibull", "--rows", "12", "--cols", "15", "--seeds", "8", "--P", "0.8",
            "--stress", "0.6", "--stress", "0.66", "--horizon", "3000"],
    }
    engine = {layout: [] for layout in LAYOUTS}
    walls = {name: {layout: [] for layout in COMMAND_LAYOUTS} for name in commands}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "prepared.npz")
        child(PREPARE.format(here=HERE, path=path), "jax")
        for r in range(args.rounds):
            order = list(LAYOUTS) if r % 2 == 0 else list(LAYOUTS)[::-1]
            for layout in order:
                out = child(ENGINE.format(layout=layout, here=HERE, path=path,
                                          n_single=n_single, n_batch=n_batch, reps=reps),
                            layout)
                engine[layout].append(json.loads(out.split("RESULT", 1)[1]))
                for name, words in commands.items():
                    if layout in COMMAND_LAYOUTS:
                        walls[name][layout].append(timed(words, layout_env(layout)))
                print(f"round {r + 1} {layout}: {engine[layout][-1]}", flush=True)
        same = {name: all(np.array_equal(np.load(f"{path}.{name}.jax.npy"),
                                         np.load(f"{path}.{name}.{layout}.npy"))
                          for layout in LAYOUTS)
                for name in ("single", "batch32")}
    rows = {}
    for key, label in (("single", "engine 12x15 single, steps/s"),
                       ("batch32", "engine 12x15 B = 32, sample-steps/s")):
        best = {layout: max(e[key] for e in engine[layout]) for layout in LAYOUTS}
        rows[label] = {**best, "cores_over_jax": best["cores"] / best["jax"],
                       "all": {layout: [e[key] for e in engine[layout]] for layout in LAYOUTS}}
    for name in commands:
        best = {layout: min(walls[name][layout]) for layout in COMMAND_LAYOUTS}
        rows[f"{name}, wall s"] = {**best, "cores_over_jax": best["cores"] / best["jax"],
                                   "all": walls[name]}
    devices = {layout: engine[layout][0]["devices"] for layout in LAYOUTS}
    print(f"\n| figure | JAX's layout ({devices['jax']} device) | one device per core "
          f"({devices['cores']}) | cores / JAX | one device, one thread |")
    print("|---|---|---|---|---|")
    for label, row in rows.items():
        one = f"{row['one-thread']:.0f}" if "one-thread" in row else "-"
        print(f"| {label} | {row['jax']:.0f} | {row['cores']:.0f} | "
              f"{row['cores_over_jax']:.2f} | {one} |")
    print(f"final positions bit for bit the same under every layout: {same}")
    result = {"machine": machine(), "devices": devices, "rows": rows,
              "positions_identical": same, "rounds": args.rounds,
              "steps": {"single": n_single, "batch32": n_batch}, "repetitions": reps,
              "load_average": os.getloadavg()}
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=2)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
