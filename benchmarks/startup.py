"""Start-up time of the command line: `nanogel --help` (the command table only, no JAX)
and a command's own help (its module, JAX included), each the minimum wall time over
repetitions of a fresh process.

Usage: ``python benchmarks/startup.py [--reps 5] [--out benchmarks/results/startup.json]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = (["--help"], ["stretchh"], ["stretch", "--help"], ["glsm-creep", "--help"])


def wall(argv: list[str], reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "nanogel_jax", *argv], capture_output=True,
                       cwd=ROOT, check=False)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "startup.json"))
    args = parser.parse_args()
    rows = {" ".join(a): round(wall(a, args.reps), 3) for a in CASES}
    print(f"{'command':<28}{'wall s (min of ' + str(args.reps) + ')':>22}")
    for k, v in rows.items():
        print(f"nanogel {k:<20}{v:>22.3f}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    Path(args.out).write_text(json.dumps({"wall_s": rows, "reps": args.reps,
                                          "load_average_1min": load,
                                          "cores": os.cpu_count()}, indent=1))
    print(f"load average {load}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
