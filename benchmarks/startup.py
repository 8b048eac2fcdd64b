"""Start-up time of the command line: `nanogel --help` (the command table only, no JAX)
and a command's own help (its module, JAX included); and of the first model in Python
(a fresh interpreter that imports nanogel_jax and builds the initial state of a 12x15
sample), as nanogel_jax loads jax-md's two modules alone (`nanogel_jax/jaxmd.py`) and,
for comparison in the same run, after `import jax_md` (jax-md whole). Each figure is the
minimum wall time over repetitions of a fresh process.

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
FIRST_MODEL = "import nanogel_jax as ng; ng.init_state(ng.make_model(12, 15), 0)"
PYTHON_CASES = {"first model": FIRST_MODEL,
                "first model after import jax_md": "import jax_md; " + FIRST_MODEL}


def wall(argv: list[str], reps: int, check: bool = False) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *argv], capture_output=True, cwd=ROOT, check=check)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "startup.json"))
    args = parser.parse_args()
    rows = {" ".join(a): round(wall(["-m", "nanogel_jax", *a], args.reps), 3) for a in CASES}
    python = {}
    for _ in range(args.reps):  # the two Python cases alternate, one fresh process each
        for name, code in PYTHON_CASES.items():
            python.setdefault(name, []).append(wall(["-c", code], 1, check=True))
    python = {k: round(min(v), 3) for k, v in python.items()}
    print(f"{'command':<40}{'wall s (min of ' + str(args.reps) + ')':>22}")
    for k, v in rows.items():
        print(f"{'nanogel ' + k:<40}{v:>22.3f}")
    for k, v in python.items():
        print(f"{'python: ' + k:<40}{v:>22.3f}")
    ratio = python["first model after import jax_md"] / python["first model"]
    print(f"first model with jax-md whole / with its two modules: {ratio:.2f}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    Path(args.out).write_text(json.dumps({"wall_s": rows, "python_wall_s": python,
                                          "jax_md_whole_over_two_modules": round(ratio, 2),
                                          "first_model": FIRST_MODEL, "reps": args.reps,
                                          "load_average_1min": load,
                                          "cores": os.cpu_count()}, indent=1))
    print(f"load average {load}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
