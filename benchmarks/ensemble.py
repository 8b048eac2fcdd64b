"""Ensemble throughput: one batched run against a Python loop over single runs.

For the 12x15 sample (RK4, kinetics on, default model) and batch sizes 1, 8, 32, 128:

* ``batched``: sample-steps per second of one ``ng.run`` on a batch of ``B`` states
  (``vmap`` inside one compiled call), best of ``--repeats``;
* ``loop``: the same ``B`` members as ``B`` single runs in a Python loop;
* ``sharded``: the batched run laid over ``--devices`` host devices
  (``XLA_FLAGS=--xla_force_host_platform_device_count``, in a subprocess), as
  ``run_ensemble`` does on its own when a process sees several devices;
* peak device memory per realisation: XLA's ``memory_analysis()`` of the compiled
  program (arguments + outputs + temporaries) divided by ``B``;
* a profile of one step's parts (forces, kinetics, candidate refresh), single against
  vmapped at B = 32, in microseconds per sample.

States are unprepared (``init_state``): every step does the same fixed-shape work, so
the throughput does not depend on the preparation. Writes
``benchmarks/results/ensemble.json``; wall-clock numbers on a shared machine are noisy.

    python benchmarks/ensemble.py [--batches 1 8 32 128] [--steps 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "ensemble.json"


def _setup():
    import jax

    import nanogel_jax as ng

    model = ng.make_model(12, 15)
    return jax, ng, model, ng.Params()


def _timed(jax, fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(out)
    return time.perf_counter() - t


def _program_bytes(model, state, params, n_steps):
    from nanogel_jax import ensemble

    return ensemble._program_bytes(model, state, params, n_steps, n_steps, (), None)


def batched_throughput(batches, n_steps, repeats, loop=True):
    """Sample-steps per second, batched (and looped), and memory per realisation."""
    jax, ng, model, params = _setup()
    states = [ng.init_state(model, s) for s in range(max(batches))]

    def run(batch):
        return ng.run(model, batch, params, n_steps)[0].positions

    def run_loop(members):
        return [run(s) for s in members]

    rows = []
    for B in batches:
        batch = ng.stack_states(states[:B]) if B > 1 else states[0]
        compile_s = _timed(jax, run, batch)
        t_batch, t_loop = [], []
        for _ in range(repeats):
            t_batch.append(_timed(jax, run, batch))
            if loop:
                t_loop.append(_timed(jax, run_loop, states[:B]))
        mem = _program_bytes(model, ng.stack_states(states[:B]), params, n_steps)
        row = {"batch": B, "steps": n_steps, "compile_and_first_run_s": compile_s,
               "batched_s": min(t_batch), "batched_sample_steps_per_s": B * n_steps / min(t_batch),
               "program_bytes": mem, "bytes_per_realisation": mem / B}
        if loop:
            row.update(loop_s=min(t_loop), loop_sample_steps_per_s=B * n_steps / min(t_loop),
                       ratio=min(t_loop) / min(t_batch))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def profile(B=32, n=50):
    """Microseconds per sample of one step's parts, single against vmapped at ``B``."""
    jax, ng, model, params = _setup()
    from nanogel_jax import draws, kinetics, potentials

    one = ng.init_state(model, 0)
    many = ng.stack_states([ng.init_state(model, s) for s in range(B)])

    def per_sample(f, x, b):
        f = jax.jit(f)
        jax.block_until_ready(f(x))
        best = min(_timed(jax, lambda: [f(x) for _ in range(n)]) for _ in range(3))
        return best / n / b * 1e6

    def forces(s):
        return potentials.network_forces(s.positions, s.bonds, params)

    def kin(s):
        _, r = potentials.slot_vectors(s.positions, s.bonds)
        u = draws.uniform(s.key, s.step, r.shape[0], r.dtype, model.rng)
        return kinetics.kinetics_step(s.bonds, r, u, params, inter_valence=model.topology
                                      .inter_valence, scheme=model.scheme,
                                      reform_law=model.reform_law, reform=model.reform)

    from nanogel_jax import candidates

    step = ng.make_step(model)
    step_b = ng.make_step(model, batch_axis="b")  # as ng.run builds it for a batch

    def refresh(s):  # forced; in a run it happens only once a node moved > skin/2
        return candidates.refresh(s.bonds, s.neighbours, s.positions, s.notch,
                                  params.r_cut + model.skin)

    parts = {"forces (one evaluation)": (forces, forces), "kinetics": (kin, kin),
             "step (trigger checked, no refresh)": (lambda s: step(s, params, True)[0],
                                                    lambda s: step_b(s, params, True)[0]),
             "candidate refresh (forced)": (refresh, refresh)}
    out = {}
    for name, (f, f_b) in parts.items():
        out[name] = {"single_us": per_sample(f, one, 1),
                     "vmapped_us_per_sample": per_sample(jax.vmap(f_b, axis_name="b"),
                                                         many, B)}
        print(name, json.dumps(out[name]), flush=True)
    return out


def sharded(batches, n_steps, repeats, devices):
    """The batched rows again in a subprocess that sees ``devices`` host devices."""
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    cmd = [sys.executable, __file__, "--_sharded", "--steps", str(n_steps), "--repeats",
           str(repeats), "--batches", *map(str, batches)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _sharded_child(batches, n_steps, repeats):
    jax, ng, model, params = _setup()
    from nanogel_jax import distributed

    sharding = distributed.batch_sharding()
    n_dev = jax.local_device_count()
    states = [ng.init_state(model, s) for s in range(max(batches))]

    def run(batch):
        return ng.run(model, batch, params, n_steps)[0].positions

    rows = []
    for B in batches:
        if B % n_dev:
            continue
        batch = distributed.shard_batch(ng.stack_states(states[:B]), sharding)
        _timed(jax, run, batch)
        best = min(_timed(jax, run, batch) for _ in range(repeats))
        rows.append({"batch": B, "devices": n_dev, "sharded_s": best,
                     "sharded_sample_steps_per_s": B * n_steps / best})
    print(json.dumps(rows))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 8, 32, 128])
    ap.add_argument("--steps", type=int, default=200, help="steps per timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--devices", type=int, default=2, help="host devices of the sharded rows")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--_sharded", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--profile-only", action="store_true",
                    help="rerun only the profile and replace it in the existing JSON")
    args = ap.parse_args(argv)
    if args._sharded:
        return _sharded_child(args.batches, args.steps, args.repeats)
    if args.profile_only:
        result = json.loads(RESULTS.read_text())
        result["profile_B32"] = profile()
        RESULTS.write_text(json.dumps(result, indent=2) + "\n")
        return None
    rows = batched_throughput(args.batches, args.steps, args.repeats)
    shard_rows = {r["batch"]: r for r in sharded(args.batches, args.steps, args.repeats,
                                                 args.devices)}
    for r in rows:
        if r["batch"] in shard_rows:
            s = shard_rows[r["batch"]]
            r.update(devices=s["devices"], sharded_s=s["sharded_s"],
                     sharded_sample_steps_per_s=s["sharded_sample_steps_per_s"],
                     sharded_ratio=r["loop_s"] / s["sharded_s"])
    prof = None if args.no_profile else profile()
    import jax

    result = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                          "cpus": os.cpu_count(), "backend": jax.default_backend(),
                          "jax": jax.__version__},
              "sample": "12x15", "model": "default (rk4, kinetics on, loading free)",
              "rows": rows, "profile_B32": prof,
              "note": "ratio = loop time / batched time for the same B members and steps "
                      "(per-sample throughput ratio); best of repeats; shared 2-core machine"}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\n{'B':>5} {'batched sps':>12} {'loop sps':>10} {'ratio':>6} "
          f"{'sharded sps':>12} {'ratio':>6} {'KiB/realis.':>11}")
    for r in rows:
        print(f"{r['batch']:>5} {r['batched_sample_steps_per_s']:>12.0f} "
              f"{r['loop_sample_steps_per_s']:>10.0f} {r['ratio']:>6.2f} "
              f"{r.get('sharded_sample_steps_per_s', float('nan')):>12.0f} "
              f"{r.get('sharded_ratio', float('nan')):>6.2f} "
              f"{r['bytes_per_realisation'] / 1024:>11.0f}")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
