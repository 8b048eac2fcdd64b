"""What the persistent compilation cache of the ``nanogel`` command saves: the wall time of
a command in a new process with an empty cache (it compiles every program and keeps
them), the same command again (it reads them back), and with the cache switched off
(``NANOGEL_COMPILATION_CACHE=off``: it compiles everything again), in one run.

Usage: ``python benchmarks/compile_cache.py [--rows 8 --cols 10 --seeds 8] [--out ...json]``

Each command is ``python -m nanogel_jax <command> ... --no-progress`` in a fresh
interpreter, its cache in a temporary ``XDG_CACHE_HOME``; the wall time includes the
interpreter's start and JAX's import. Nothing here is asserted; the figures are written
to ``benchmarks/results/compile_cache.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from throughput import machine  # noqa: E402


def timed(argv, env) -> float:
    """Wall seconds of ``python -m nanogel_jax *argv`` in a new process."""
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "nanogel_jax", *argv, "--out",
                               str(Path(out) / "run"), "--no-progress"], env=env,
                              capture_output=True, text=True)
        wall = time.perf_counter() - t
    if done.returncode:
        raise SystemExit(f"{' '.join(argv)} failed:\n{done.stderr[-2000:]}")
    return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=8)
    ap.add_argument("--cols", type=int, default=10)
    ap.add_argument("--seeds", type=int, default=8, help="realisations per sweep point")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                         "compile_cache.json"))
    args = ap.parse_args(argv)
    sample = ["--rows", str(args.rows), "--cols", str(args.cols), "--seeds", str(args.seeds)]
    commands = {
        "weibull (2 stresses, 3000 steps)": ["weibull", *sample, "--P", "0.8", "--stress",
                                             "0.6", "--stress", "0.66", "--horizon", "3000"],
        "stretch (2 P, to strain 0.02)": ["stretch", *sample, "--P", "0.8", "--P", "1.0",
                                          "--speed", "1e-2", "--max-strain", "0.02"],
    }
    base = {k: v for k, v in os.environ.items()
            if k not in ("JAX_COMPILATION_CACHE_DIR", "NANOGEL_COMPILATION_CACHE")}
    rows = {}
    for name, words in commands.items():
        with tempfile.TemporaryDirectory() as home:
            env = {**base, "XDG_CACHE_HOME": home}
            first = timed(words, env)
            again = timed(words, env)
            size = sum(p.stat().st_size for p in Path(home).rglob("*") if p.is_file())
        off = timed(words, {**base, "NANOGEL_COMPILATION_CACHE": "off"})
        rows[name] = {"first_s": first, "repeat_s": again, "cache_off_s": off,
                      "repeat_over_off": again / off, "cache_mib": size / 2**20}
    print(f"{'command':34s} {'first s':>8s} {'repeat s':>9s} {'off s':>7s} {'rep/off':>8s}"
          f" {'cache MiB':>10s}")
    for name, r in rows.items():
        print(f"{name:34s} {r['first_s']:8.1f} {r['repeat_s']:9.1f} {r['cache_off_s']:7.1f} "
              f"{r['repeat_over_off']:8.2f} {r['cache_mib']:10.1f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"machine": machine(), "load": os.getloadavg(),
                                          "rows": rows, "sample": sample}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
