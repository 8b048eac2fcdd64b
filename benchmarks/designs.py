"""Wall time of the publication-size designs, as a user runs them (the command line
in-process, preparation, fracture checks and run folder included), on this machine.

Usage: ``python benchmarks/designs.py DESIGN [--work DIR] [--out ...json]``

* ``constant-stress``: ``nanogel weibull`` on 12x15, P = 0.5 .. 1.0 (6 values) x the 10
  default stresses x 8 seeds, horizon 1e4 steps, RK4 dt = 0.01: 4.8e6 sample-steps
  as designed (a realisation that fractures stops costing work, so fewer run).
* ``stretch``, ``stretch-fast``: ``nanogel stretch`` on 12x15 at V = 1e-3 d/tau
  (``--units intra``), P = 0.8 and 1.0 paired, 8 seeds, to strain 0.6, with the
  default integrator (RK4 dt = 0.01) and with ``--preset fast`` (Euler dt = 0.04).

Each design runs in its own run folder under ``--work`` (default
``benchmarks/runs/``, not committed) and can be interrupted and continued with
``--resume``: the wall time then adds up the sessions (``wall.json`` in the folder).
Its row is written into ``benchmarks/results/designs.json`` (other rows kept), with
the machine, the load average and the numbers the design produced. Nothing here is
asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from throughput import machine  # noqa: E402

from nanogel_jax.cli import main  # noqa: E402

SAMPLE = ["--rows", "12", "--cols", "15", "--no-progress"]
P_DESIGN = ["--P", "0.5", "--P", "0.6", "--P", "0.7", "--P", "0.8", "--P", "0.9", "--P", "1.0"]
STRETCH = [*SAMPLE, "--P", "0.8", "--P", "1.0", "--paired", "--seeds", "8", "--units",
           "intra", "--speed", "1e-3", "--max-strain", "0.6"]
DESIGNS = {
    "constant-stress": ("weibull", [*SAMPLE, *P_DESIGN, "--seeds", "8", "--horizon", "10000"]),
    "stretch": ("stretch", STRETCH),
    "stretch-fast": ("stretch", [*STRETCH, "--preset", "fast"]),
}


def _sample_steps(command: str, folder: Path, result: dict) -> dict:
    """Designed and executed loading sample-steps of the finished run (a fractured
    constant-stress realisation stops at its fracture check; a stretch batch runs
    until all of it has fractured)."""
    if command == "weibull":
        horizon = result["horizon_steps"]
        parts = [np.load(p) for p in sorted((folder / "parts").glob("stream-*.npz"))]
        stopped = np.concatenate([p["stopped"] for p in parts])
        stop_step = np.concatenate([p["stop_step"] for p in parts])
        return {"designed": int(stopped.size * horizon),
                "executed": int(np.where(stopped, stop_step, horizon).sum())}
    records = np.load(folder / "result.npz")
    n_records = len(records[f"P{result['P'][0]:g}_strain"])
    members = len(result["P"]) * len(next(iter(result["seeds"].values())))
    return {"executed": int(n_records * result["record_every_steps"] * members)}


def run(design: str, work: Path, resume: bool) -> dict:
    command, argv = DESIGNS[design]
    folder = work / design
    wall_file = folder / "wall.json"
    before = json.loads(wall_file.read_text())["wall_s"] if resume and wall_file.exists() else 0
    t0 = time.perf_counter()
    status = main([command, *argv, "--out", str(folder), *(["--resume"] if resume else
                                                            ["--overwrite"])])
    wall = before + time.perf_counter() - t0
    wall_file.write_text(json.dumps({"wall_s": wall}))
    if status:
        raise SystemExit(status)
    result = json.loads((folder / "result.json").read_text())
    row = {"design": design, "command": " ".join(["nanogel", command, *argv]),
           "wall_s": wall, "wall_min": wall / 60, "load_average": os.getloadavg(),
           "sample_steps": _sample_steps(command, folder, result)}
    if command == "weibull":
        row["p_break"] = {P: e["p_break"] for P, e in result["per_P"].items()}
        row["sigma"] = result["sigma"]
    else:
        row["fracture_strain"] = {P: e["fracture_strain"] for P, e in result["per_P"].items()}
    row["sample_steps_per_s"] = row["sample_steps"]["executed"] / wall
    return row


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("design", choices=sorted(DESIGNS))
    ap.add_argument("--work", default=str(Path(__file__).parent / "runs"))
    ap.add_argument("--resume", action="store_true", help="continue an interrupted design")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "designs.json"))
    args = ap.parse_args(argv)
    row = run(args.design, Path(args.work), args.resume)
    out = Path(args.out)
    data = json.loads(out.read_text()) if out.exists() else {"rows": {}}
    data["machine"] = machine()
    data["rows"][args.design] = row
    out.write_text(json.dumps(data, indent=2))
    print("| design | wall (min) | executed sample-steps | sample-steps/s | load |")
    print("|---|---|---|---|---|")
    for r in data["rows"].values():
        print(f"| {r['design']} | {r['wall_min']:.1f} | {r['sample_steps']['executed']:.3g} | "
              f"{r['sample_steps_per_s']:.0f} | {r['load_average'][0]:.1f} |")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main_())
