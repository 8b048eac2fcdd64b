"""The bad-input campaign: every case of a table of bad inputs and faults, run the way a
user would, classified by what happened; then Ctrl-C and SIGTERM during a sweep.

Usage: ``python benchmarks/campaign.py [--out benchmarks/results/campaign.json]
[--interrupts 3]``

Cases are the refusal tables of ``tests/test_cli_refusals.py`` (every bad option of every
network scene and of the other commands), unusable run folders, the Python API's bad
inputs, and degenerate physics that runs but must say so. Each command-line case runs
through ``nanogel_jax.cli.main`` in this process with a listener on XLA compilations;
each is one of

* ``refused before anything ran``: exit status 2, one line on stderr, nothing compiled,
  the run folder not created or left as it was;
* ``refused late``: refused, but only after compiling or writing into the folder;
* ``stopped with a diagnosis``: a run that began and stopped with one line naming the
  cause (a diverging time step);
* ``accepted with a warning``: it ran and said why its numbers are suspect;
* ``accepted silently``: it ran and said nothing (for a bad case: a failure);
* ``traceback``: an exception escaped (a failure).

The interrupt tries start a small Weibull sweep in a subprocess, send SIGINT (or SIGTERM)
after its first part is written, and count a try as clean when the exit status is 130
(143), stderr holds the one-line resume hint and no traceback or crash.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io as text_io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import jax.monitoring
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import nanogel_jax as ng  # noqa: E402
from nanogel_jax import io, memory  # noqa: E402
from nanogel_jax.cli import main  # noqa: E402

CLASSES = ("refused before anything ran", "refused late", "stopped with a diagnosis",
           "accepted with a warning", "accepted silently", "traceback")
BAD_CLASSES = ("refused late", "accepted silently", "traceback")


def _refusal_tables():
    spec = importlib.util.spec_from_file_location("refusals",
                                                  ROOT / "tests" / "test_cli_refusals.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Compiles:
    def __init__(self):
        # jax-md's modules evaluate a few jnp constants when imported: import them first,
        # so what is counted is the commands themselves
        from nanogel_jax import jaxmd  # noqa: F401

        self.count = 0
        jax.monitoring.register_event_duration_secs_listener(self)

    def __call__(self, event, duration, **kwargs):
        if event.startswith("/jax/core/compile"):
            self.count += 1


def _contents(folder: Path) -> dict:
    if not folder.exists():
        return {}
    return {str(p): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def run_cli(argv: list[str], out: Path, compiles: _Compiles, expect_run: bool = False) -> dict:
    """One command-line case, classified."""
    before, n0 = _contents(out), compiles.count
    err, std = text_io.StringIO(), text_io.StringIO()
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # jax-md's int64 -> int32 notice
            code = main([*argv, "--out", str(out)])
    except BaseException as exc:  # noqa: BLE001 - classified, not hidden
        return {"argv": argv, "class": "traceback", "detail": repr(exc)[:300]}
    wall = time.perf_counter() - t0
    lines = [x for x in err.getvalue().splitlines() if x.strip() and "%|" not in x]
    compiled = compiles.count > n0
    touched = _contents(out) != before
    said = " | ".join(lines)[-400:]
    if code == 2:
        klass = ("refused before anything ran" if len(lines) == 1 and not compiled
                 and not touched else "refused late")
    elif code == 0:
        text = std.getvalue() + err.getvalue()
        klass = "accepted with a warning" if "warning" in text else "accepted silently"
        said = " | ".join(x for x in text.splitlines() if "warning" in x)[:400]
    else:
        klass = "stopped with a diagnosis" if len(lines) == 1 else "traceback"
    return {"argv": argv, "class": klass, "exit": code, "said": said, "compiled": compiled,
            "wall_s": round(wall, 2), "expected_run": expect_run}


def run_api(name: str, fn, compiles: _Compiles) -> dict:
    """One Python-API case: a ValueError/TypeError before any compilation is a refusal
    before anything ran; a CapacityError or NonFiniteError after running, a diagnosis."""
    n0 = compiles.count
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            fn()
    except (ValueError, TypeError) as exc:
        klass = "refused before anything ran" if compiles.count == n0 else "refused late"
        return {"api": name, "class": klass, "said": str(exc)[:400]}
    except (ng.CapacityError, ng.NonFiniteError) as exc:
        return {"api": name, "class": "stopped with a diagnosis", "said": str(exc)[:400]}
    except Exception as exc:  # noqa: BLE001
        return {"api": name, "class": "traceback", "said": repr(exc)[:400]}
    return {"api": name, "class": "accepted silently", "said": ""}


def cli_cases(tables, tmp: Path) -> list[tuple[list[str], Path, bool]]:
    """(argv, run folder, expected to run) of every command-line case."""
    scenes, cases = tables.SCENES, []
    fresh = iter(range(10**6))

    def folder():
        return tmp / f"run{next(fresh)}"

    for command, bad, _ in tables.CASES:
        cases.append(([*scenes[command], *bad], folder(), False))
    for argv in (["demo", "--rows", "2", "--cols", "3", "--steps", "0"],
                 ["demo", "--rows", "2", "--cols", "3", "--skin", "inf"],
                 ["draw", "--rows", "2", "--cols", "3", "--kappa_inter", "0"],
                 ["draw", "--rows", "2", "--cols", "3", "--kappa", "-1"],
                 ["preparation", *tables.TINY, "--n-equilibrate=-1"],
                 ["stretch", "--rows", "10000", "--cols", "10", "--seeds", "1"],
                 ["stretch", *tables.TINY, "--seeds", "0"],
                 ["weibull", *tables.TINY, "--stress", "-0.1"],
                 ["rate-sweep", *tables.TINY, "--speed", "0"],
                 ["tune", "--target", str(tmp / "missing.npy")]):
        cases.append((argv, folder(), False))
    # unusable run folders
    stranger = folder()
    io.save_part(stranger, "P0.8", {"fracture_strain": np.array([0.1])})
    cases.append((scenes["stretch"], stranger, False))
    cases.append(([*scenes["stretch"], "--resume"], stranger, False))
    a_file = tmp / "a_file"
    a_file.write_text("x")
    cases += [(scenes["stretch"], a_file, False), (scenes["stretch"], a_file / "run", False),
              ([*scenes["stretch"], "--resume"], a_file, False)]
    for text in ("{not json", "[1, 2]", ""):
        broken = folder()
        broken.mkdir()
        (broken / io.MANIFEST).write_text(text)
        cases.append(([*scenes["stretch"], "--resume"], broken, False))
    # degenerate physics: runs, and must say what is wrong with its numbers
    for extra in (["--kT", "1e-6"], ["--U0_labile", "0", "--U0_stable", "0"]):
        cases.append(([*scenes["stretch"], *extra], folder(), True))
    return cases


def api_cases() -> list[tuple[str, object]]:
    model = ng.make_model(2, 3, loading="stress")
    batch = ng.stack_states([ng.init_state(model, s) for s in (0, 1)])
    wide = ng.make_model(2, 4, loading="stress")
    velocity = ng.make_model(3, 5, loading="velocity")
    one, other = ng.init_state(model, 0), ng.init_state(wide, 1)

    def run(params, state=batch):
        return lambda: ng.run(model, state, params, 10)

    return [
        ("run, batched P = [0.8, 1.5]", run(ng.Params(P=np.array([0.8, 1.5])))),
        ("run, batched dt = [-0.01, 0.01]", run(ng.Params(dt=np.array([-0.01, 0.01])))),
        ("run, batched kT = [2.8e-4, nan]", run(ng.Params(kT=np.array([2.8e-4, np.nan])))),
        ("run, P of 3 members for 2", run(ng.Params(P=np.full(3, 0.8)))),
        ("run, vector P unbatched", run(ng.Params(P=np.full(2, 0.8)), ng.init_state(model, 0))),
        ("run, P = 'high'", run(ng.Params(P="high"))),
        ("run, U0_stable = -100", run(ng.Params(U0_stable=-100.0))),
        ("run, n_steps = 0", lambda: ng.run(model, batch, ng.Params(), 0)),
        ("stack_states, two samples", lambda: ng.stack_states([one, other])),
        ("stack_states, already batched", lambda: ng.stack_states([batch, batch])),
        ("make_model, cols = 1 under load", lambda: ng.make_model(3, 1, loading="velocity")),
        ("make_model, rows = 0", lambda: ng.make_model(0, 3)),
        ("make_model, r_cut = 0.5", lambda: ng.make_model(2, 3, r_cut=0.5)),
        ("make_model, integrator = 'rk5'", lambda: ng.make_model(2, 3, integrator="rk5")),
        ("make_model, 10000 x 10", lambda: ng.make_model(10000, 10)),
        ("run, rk4 at dt = 0.25 (diverges)", lambda: ng.run(
            velocity, ng.init_state(velocity, 0), ng.Params(dt=0.25, speed=1e-3), 2000,
            record_every=100)),
    ]


SWEEP = ["weibull", "--rows", "2", "--cols", "3", "--horizon", "40000", "--check-every",
         "1000", "--n-equilibrate", "20", "--seeds", "2", "--P", "0.8", "--stress", "0.05",
         "--stress", "0.06", "--no-progress"]


# A command started in the background of a shell inherits SIGINT ignored (and Python then
# keeps it ignored): the sweep is started with Ctrl-C's handler, as a terminal's foreground
# job has it (set in the child itself: no preexec_fn in a process running JAX's threads).
FOREGROUND = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler);"
              " runpy.run_module('nanogel_jax', run_name='__main__', alter_sys=True)")


def interrupt(sig: int, out: Path) -> dict:
    """Start a sweep, signal it after its first part, classify its ending."""
    proc = subprocess.Popen([sys.executable, "-c", FOREGROUND, *SWEEP, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    deadline = time.time() + 600
    while not list((out / "parts").glob("*.npz")) and time.time() < deadline:
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    want = 130 if sig == signal.SIGINT else 143
    clean = (proc.returncode == want and "finished parts are kept" in err
             and "Traceback" not in err and "pure virtual" not in err)
    return {"signal": signal.Signals(sig).name, "exit": proc.returncode, "clean": clean}


def main_(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "campaign.json"))
    parser.add_argument("--interrupts", type=int, default=3,
                        help="tries per signal (SIGINT, SIGTERM)")
    args = parser.parse_args(argv)
    tables = _refusal_tables()
    compiles = _Compiles()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for argv_, out, expect_run in cli_cases(tables, Path(tmp)):
            results.append(run_cli(argv_, out, compiles, expect_run))
            print(f"{results[-1]['class']:<28} nanogel {' '.join(argv_)}", flush=True)
        for name, fn in api_cases():
            results.append(run_api(name, fn, compiles))
            print(f"{results[-1]['class']:<28} {name}", flush=True)
        tries = [interrupt(sig, Path(tmp) / f"cut{sig}_{k}")
                 for sig in (signal.SIGINT, signal.SIGTERM) for k in range(args.interrupts)]
    counts = {c: sum(r["class"] == c for r in results) for c in CLASSES}
    print(f"\n{'what happened':<30}{'cases':>6}")
    for c in CLASSES:
        print(f"{c:<30}{counts[c]:>6}")
    print(f"{'total':<30}{len(results):>6}")
    clean = sum(t["clean"] for t in tries)
    endings = ", ".join(f"{t['signal']} -> {t['exit']}" for t in tries)
    print(f"interrupts clean: {clean} of {len(tries)} ({endings})")
    payload = {"counts": counts, "total": len(results), "interrupts": tries,
               "available_memory_GiB": round((memory.available_bytes() or 0) / 2**30, 1),
               "cases": results}
    Path(args.out).write_text(json.dumps(payload, indent=1))
    print(f"wrote {args.out}")
    return int(any(counts[c] for c in BAD_CLASSES) or clean < len(tries))


if __name__ == "__main__":
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    raise SystemExit(main_())
