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

from pathlib import Path

from .experiments.publication import experiments, run_all
from .experiments.report import HOLDS


def _reproduce(args) -> int:
    out = Path(args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce"))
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
