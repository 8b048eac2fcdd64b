r"""``nanogel reproduce``: the publication's experiments (docs/model.md s.3-5) with the
defaults, one run folder each under ``--out``, and their report.

The experiments and the runner: :mod:`nanogel_jax.experiments.publication` (``--quick``
is its 8x10 variant with fewer realisations); the report (``summary.json``,
``report.md``, ``figures/``): :mod:`nanogel_jax.experiments.report`; the qualitative
claims of docs/model.md s.4 it checks: :mod:`nanogel_jax.analysis.claims`. Finished
experiments are skipped and interrupted ones resumed, so the same command continues a
reproduction across sittings.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .experiments.publication import experiments, run_all
from .experiments.report import HOLDS


def _hint_cpu_devices() -> None:
    """On a multi-core CPU with one XLA device, say how to use the cores.

    One CPU device spreads a small batch (the slow pulls run 2-24 members) over one core
    only; one host device per core shards each batch and about doubles the speed on two
    cores. The committed reports ran with two; every result records the count
    (``versions.devices``).
    """
    import os

    import jax

    cores = os.cpu_count() or 1
    if jax.default_backend() == "cpu" and jax.device_count() == 1 and cores > 1:
        print(f"nanogel reproduce: one CPU device on {cores} cores; the committed reports "
              "ran with XLA_FLAGS=--xla_force_host_platform_device_count=2 (about twice as "
              "fast here)", file=sys.stderr)


def _reproduce(args) -> int:
    out = Path(args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce"))
    _hint_cpu_devices()
    summary = run_all(out, args.quick, only=args.only, progress=args.progress)
    for c in summary["claims"]:
        print(f"  {HOLDS[c['holds']]:3}  {c['claim']}: {c['measured']}")
    return 0


def register(sub) -> None:
    from .cli import Formatter, command_help

    p = sub.add_parser("reproduce", formatter_class=Formatter, help=command_help("reproduce"))
    p.add_argument("--quick", action="store_true",
                   help="the 8x10 variant with fewer realisations (~14 min on 2 cores)")
    p.add_argument("--out", default=None,
                   help="folder of the run folders (default runs/reproduce[-quick])")
    p.add_argument("--only", action="append", default=None,
                   help="run only this experiment (repeatable); names: " + ", ".join(
                       e.name for e in experiments()))
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bars")
    p.set_defaults(func=_reproduce)
    p.description = ("Finished experiments are skipped and interrupted ones resumed, so the "
                     "same command continues a reproduction across sittings.\n\nfull: "
                     + "; ".join(e.what for e in experiments())
                     + "\nquick: " + "; ".join(e.what for e in experiments(True)))
