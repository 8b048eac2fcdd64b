r"""The open readings of the model put to the publication's experiments.

Plans (lists of :class:`~nanogel_jax.experiments.pull.PairedPull`, each into its own
folder under ``--out``, default ``docs/results/readings``, where the finished results
and the checkpoints of unfinished pulls are committed):

* ``validation``: the presets ``fast`` and ``faster`` (explicit Euler at
  :math:`\Delta t = 0.02\tau` and :math:`0.04\tau`, float32, with the default's draws)
  and Euler at :math:`0.04\tau` drawing its own numbers against the default (RK4,
  :math:`\Delta t = 0.01\tau`) on 8x10 samples at V = 3e-4, 1.67e-4 and 1e-4 d/tau,
  8 paired seeds, P = 0.8 and 1 (the default pull at 1.67e-4 to strain 0.25 only and at
  1e-4 to 0.2, past the all-stable fracture); further blocks of seeds 8-15 to 40-47 at
  3e-4 for both presets and the default, of seeds 8-15 and 16-23 at the slower
  speeds and of seeds 24-31 at 1.67e-4; the preset ``fast`` alone against the default
  at the faster speeds of the scenes on 8x10, 1.67e-3 d/tau (the rate sweep's fastest;
  seeds 0-15) and 1e-3 d/tau (seeds 0-87), to strain 0.45; and ``fast`` against the
  default on 12x15 at 1.67e-4 d/tau (the headline ``bond`` pulls' speed; 8 seeds, to
  strain 0.25) and on 8x10 at 5e-5 and 1.67e-5 d/tau (the rate sweep's 3e-4 and 1e-4
  d/tau_bond; 8 seeds, and seeds 8-31 at 1.67e-5, to strain 0.2). The settings,
  criteria and the table: :mod:`nanogel_jax.experiments.validation`.
* ``headline``: the publication's stretch on 12x15 samples at V = 1e-3 in each units
  reading (``intra``: 1e-3 d/tau; ``bond``: 1e-3 d/tau_bond = 1.67e-4 d/tau) and each
  chemistry (``pair``, ``any``), 8 paired seeds, P = 0.8 and 1, to strain 0.6. RK4
  where the budget allows; the ``bond`` reading's pulls use the fast setting where the
  validation passed at that speed.

Usage::

    nanogel readings run validation [--only NAME]
    nanogel readings status validation [--only NAME]
    nanogel readings report [--figures FOLDER]

(``python -m nanogel_jax.experiments.readings`` is the same).

Every pull resumes from its last chunk when rerun.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .. import io
from ..analysis import statistics
from .validation import (
    DEFAULT,
    DEFAULT_END_STRAIN,
    FAST,
    FASTER,
    FASTER_OWN_DRAWS,
    LARGE_SPEEDS,
    SLOW_SWEEP_EXTRA_SEEDS,
    SLOW_SWEEP_SPEEDS,
    SPEED_EXTRA_SEEDS,
    SWEEP_EXTRA_SEEDS,
    SWEEP_SPEEDS,
    VALIDATION_SPEEDS,
    _seeds_suffix,
    _tag,
    validation_figures,
    validation_markdown,
)

PLANS = ("headline", "validation")

def plans() -> dict:
    """``{plan: {name: PairedPull}}`` for the plans of :data:`PLANS`."""
    from .pull import PairedPull

    validation = {}

    def add(setting, v, seeds=None, end=None, rows=8, cols=10):
        end = DEFAULT_END_STRAIN.get(v, 0.45) if end is None else end
        suffix, extra = ("", {}) if seeds is None else (_seeds_suffix(seeds), {"seeds": seeds})
        validation[f"{rows}x{cols}_V{v:g}_{_tag(setting)}{suffix}"] = PairedPull(
            rows, cols, v, max_strain=end, **extra, **setting)

    for setting in (FASTER, FASTER_OWN_DRAWS, DEFAULT):
        for v in VALIDATION_SPEEDS:  # the fast settings to strain 0.45
            add(setting, v, end=None if setting is DEFAULT else 0.45)
    v = VALIDATION_SPEEDS[0]
    for seeds in SPEED_EXTRA_SEEDS[v]:
        for setting in (FASTER, DEFAULT):
            add(setting, v, seeds)
    # the fast preset, against the default's pulls above (to the default's end)
    for w in VALIDATION_SPEEDS:
        add(FAST, w)
    for seeds in SPEED_EXTRA_SEEDS[v]:
        add(FAST, v, seeds)
    for w in VALIDATION_SPEEDS[1:]:  # more seeds at the slower speeds
        for seeds in SPEED_EXTRA_SEEDS[w]:
            for setting in (DEFAULT, FAST, FASTER):
                add(setting, w, seeds)
    for w in SWEEP_SPEEDS:  # the fast preset at the scenes' faster pulls
        for seeds in (None, *SWEEP_EXTRA_SEEDS[w]):
            for setting in (DEFAULT, FAST):
                add(setting, w, seeds)
    for w in SLOW_SWEEP_SPEEDS:  # the fast preset at the rate sweep's slower end
        for seeds in (None, *SLOW_SWEEP_EXTRA_SEEDS[w]):
            for setting in (DEFAULT, FAST):
                add(setting, w, seeds)
    for w in LARGE_SPEEDS:  # the fast preset on 12x15, to the default's end
        for setting in (DEFAULT, FAST):
            add(setting, w, rows=12, cols=15)
    headline = {}
    for units in ("intra", "bond"):
        setting = DEFAULT if units == "intra" else FASTER_OWN_DRAWS
        for chemistry in ("pair", "any"):
            headline[f"12x15_V1e-3{units}_{chemistry}_{_tag(setting)}"] = PairedPull(
                12, 15, 1e-3, units=units, chemistry=chemistry, max_strain=0.6, **setting)
    return {"validation": validation, "headline": headline}


def _mean(x):
    x = np.asarray(x, float)
    return float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")


def stretch_claims(result: dict, records: dict) -> dict:
    """The stretch claims of docs/model.md s.4 a paired pull can check, with numbers.

    ``result``/``records`` of :func:`~nanogel_jax.experiments.pull.run_pull` with
    ``P = (0.8, 1.0)`` (members ``k = i_P * n + i_seed``):

    * ``later`` (claim 3): paired fracture-strain difference P = 0.8 minus P = 1
      (unfractured members counted at the end strain), mean, sem, z;
    * ``coincide`` (claim 1): largest gap of the two mean stress curves below the yield
      strain (the smaller of the two mean curves' peak strains), over the all-stable
      peak stress;
    * ``P_falls`` (claim 5): mean P(eps) of the P = 0.8 sample at the start and at the
      last record before each member's fracture;
    * ``stable_only_loses`` (claim 7): the most bonds the P = 1 sample gained between two
      records and its most labile bonds (both 0 when it never forms a bond);
    * ``peak_ratio``: mean paired ratio of the peak stresses, P = 0.8 over P = 1;
    * ``drag_share``: drag at the peak over the peak stress, per P.
    """
    from ..scenes.stretch import summarise

    n = len(result["experiment"]["seeds"])
    strain = np.asarray(records["strain"], float)
    stress = np.asarray(records["stress"], float)
    a, b = slice(0, n), slice(n, 2 * n)
    pd = result["paired"]
    out = {"later": {"mean": pd["mean"], "sem": pd["sem"], "z": pd["z"],
                     "positive": pd["positive"], "n": pd["n"]}}
    # mean curves over the members still pulled at each record
    mean_a, mean_b = (summarise({k: np.asarray(v)[m] for k, v in records.items()})
                      for m in (a, b))
    mean_strain = mean_b["strain"]
    y = float(min(mean_strain[mean_a["stress_mean"].argmax()],
                  mean_strain[mean_b["stress_mean"].argmax()]))
    below = mean_strain < y
    peak_1 = float(mean_b["stress_mean"].max())
    gap = np.abs(mean_a["stress_mean"] - mean_b["stress_mean"])
    out["coincide"] = {"yield_strain": y, "max_gap_over_peak":
                       float(gap[below].max() / peak_1) if below.any() else float("nan")}
    eps_b = np.asarray(result["per_P"]["0.8"]["fracture_strain"], float)
    frac = np.asarray(records["stable_fraction"], float)[a]
    at_break = []
    for k in range(n):
        last = np.nonzero(strain[k] < (eps_b[k] if np.isfinite(eps_b[k]) else np.inf))[0]
        at_break.append(frac[k, last[-1]] if last.size else frac[k, 0])
    out["P_falls"] = {"start": float(frac[:, 0].mean()), "before_fracture":
                      float(np.mean(at_break))}
    n_total = np.asarray(records["n_total"])[b]
    out["stable_only_loses"] = {"max_gain": int(np.diff(n_total, axis=1).max()),
                                "max_labile": int(np.asarray(records["n_labile"])[b].max())}
    pk = stress.max(axis=1)
    ratio = pk[a] / pk[b]
    out["peak_ratio"] = dict(zip(("mean", "sem"), statistics.mean_sem(ratio)[:2],
                                 strict=True))
    out["drag_share"] = {P: v["drag_at_peak_mean"] / v["peak_stress_mean_sem"][0]
                         for P, v in result["per_P"].items()}
    return out


def decision_table(folder: Path) -> str:
    """Markdown: one row per finished headline pull (reading), the claims as columns."""
    head = ("| reading (chemistry, units) | V stated (model d/tau) | integrator, wall | "
            "3: eps_b(0.8) - eps_b(1), paired | eps_b 0.8 / 1 | 1: curves below yield | "
            "5: P(eps) start -> before fracture | 7: P = 1 gains | peak stress 0.8 / 1 | "
            "drag / peak (0.8, 1) |\n" + "|---" * 10 + "|")
    rows = [head]
    for name, exp in plans()["headline"].items():
        path = folder / name
        if not (path / io.RESULT).exists():
            continue
        res = io.read_json(path / io.RESULT)
        with np.load(path / "records.npz") as data:
            c = stretch_claims(res, {k: data[k] for k in data.files})
        e8 = res["per_P"]["0.8"]["fracture_strain_censored_mean_sem"]
        e1 = res["per_P"]["1"]["fracture_strain_censored_mean_sem"]
        lab = res["units_labels"]["stress"]
        rows.append(
            f"| {exp.chemistry}, {exp.units} | {exp.speed:g} {res['units_labels']['speed']} "
            f"({res['model_speed_d_per_tau']:.3g}) | {res['integrator']}, "
            f"{res['wall_s'] / 60:.0f} min | {c['later']['mean']:+.3f} +- "
            f"{c['later']['sem']:.3f} (z {c['later']['z']:.1f}, {c['later']['positive']}/"
            f"{c['later']['n']}) | {e8[0]:.3f} +- {e8[1]:.3f} / {e1[0]:.3f} +- {e1[1]:.3f} | "
            f"gap {100 * c['coincide']['max_gap_over_peak']:.1f}% of peak below "
            f"{c['coincide']['yield_strain']:.3f} | {c['P_falls']['start']:.3f} -> "
            f"{c['P_falls']['before_fracture']:.3f} | +{c['stable_only_loses']['max_gain']} "
            f"bonds, {c['stable_only_loses']['max_labile']} labile | "
            f"{c['peak_ratio']['mean']:.2f} +- {c['peak_ratio']['sem']:.2f} ({lab}) | "
            f"{c['drag_share']['0.8']:.2f}, {c['drag_share']['1']:.2f} |")
    return "\n".join(rows)


def status_table(pulls: dict, folder: Path) -> str:
    """One line per pull of ``pulls`` (``{name: PairedPull}``) in ``folder``: its state,
    steps and strain done, wall time so far and, for a partial pull, the time left at
    its rate so far (:func:`~nanogel_jax.experiments.pull.pull_status`); a last line
    counts the states."""
    from .pull import STATES, pull_status

    width = max(map(len, pulls), default=0)
    lines, count = [], dict.fromkeys(STATES, 0)
    for name, exp in pulls.items():
        st = pull_status(exp, folder / name)
        count[st["state"]] += 1
        line = f"{name:{width}s}  {st['state']:11s}"
        if st["state"] in ("finished", "partial"):
            line += f"  strain {st['strain']:.3f} of {st['max_strain']:g}"
        if st["done"]:
            line += (f", steps {st['done']:.3g} of {st['steps']:.3g} "
                     f"({100 * st['done'] / st['steps']:.0f}%)")
        if st["state"] in ("finished", "partial"):
            line += f", wall {st['wall_s'] / 60:.0f} min"
        if st["left_s"] is not None:
            line += f", at most {st['left_s'] / 60:.0f} min left at its rate so far"
        lines.append(line)
    lines.append(", ".join(f"{n} {s}" for s, n in count.items() if n) or "no pulls")
    return "\n".join(lines)


def _add_arguments(ap: argparse.ArgumentParser) -> None:
    sub = ap.add_subparsers(dest="action", required=True)
    r = sub.add_parser("run", help="run (or resume) a plan's pulls")
    r.add_argument("plan", choices=PLANS)
    r.add_argument("--only", action="append", help="run only these names (repeatable)")
    r.add_argument("--out", default="docs/results/readings", help="folder of the pulls' folders")
    r.add_argument("--progress", action="store_true", help="a progress bar per pull")
    t = sub.add_parser("status", help="where each of a plan's pulls stands: finished, "
                       "partial (steps and strain done, wall so far, time left at its rate), "
                       "not started")
    t.add_argument("plan", choices=PLANS)
    t.add_argument("--only", action="append", help="only these names (repeatable)")
    t.add_argument("--out", default="docs/results/readings", help="folder of the pulls' folders")
    s = sub.add_parser("report", help="print the finished pulls, the validation table and "
                       "the decision table; draw each pull's figure")
    s.add_argument("--out", default="docs/results/readings", help="folder of the pulls' folders")
    s.add_argument("--figures", help="folder for one PNG per finished pull and one per "
                   "fast setting of the validation (validation_<setting>.png)")


def register(subparsers) -> None:
    """``nanogel readings run PLAN`` / ``nanogel readings report``."""
    from ..cli import Formatter, command_help

    p = subparsers.add_parser("readings", formatter_class=Formatter,
                              description=__doc__.split("\n\n")[0] + " Plans: validation "
                              "(the fast setting against RK4 at slow pulls) and headline "
                              "(12x15 at V = 1e-3 in each chemistry and units reading); "
                              "docs/reproduction.md.", help=command_help("readings"))
    _add_arguments(p)
    p.set_defaults(func=_run)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m nanogel_jax.experiments.readings",
                                 description=__doc__.split("\n\n")[0])
    _add_arguments(ap)
    return _run(ap.parse_args(argv))


def _run(args) -> int:
    from .pull import pull_figure, run_pull

    out = Path(args.out)
    if args.action in ("run", "status"):
        todo = plans()[args.plan]
        unknown = set(args.only or ()) - set(todo)
        if unknown:
            raise ValueError(f"--only: unknown names {sorted(unknown)}; plan {args.plan!r} "
                             f"has {sorted(todo)}")
        todo = {n: e for n, e in todo.items() if not args.only or n in args.only}
    if args.action == "status":
        print(status_table(todo, out))
        return 0
    if args.action == "run":
        for name, exp in todo.items():
            res = run_pull(exp, out / name, progress=args.progress)
            print(f"{name}: {res['integrator']}, wall {res['wall_s']:.0f} s, paired "
                  f"{res['paired']['mean']:+.4f} +- {res['paired']['sem']:.4f}", flush=True)
        return 0
    for name in sorted(p.name for p in out.iterdir() if (p / io.RESULT).exists()):
        res = io.read_json(out / name / io.RESULT)
        cells = ", ".join(f"P={P}: eps_b {v['fracture_strain_censored_mean_sem'][0]:.3f} +- "
                          f"{v['fracture_strain_censored_mean_sem'][1]:.3f} "
                          f"({v['n_fractured']}/{len(v['fracture_strain'])}), peak "
                          f"{v['peak_stress_mean_sem'][0]:.4f}"
                          for P, v in res["per_P"].items())
        pd = res["paired"]
        if args.figures:
            Path(args.figures).mkdir(parents=True, exist_ok=True)
            pull_figure(out / name, Path(args.figures) / f"{name}.png")
        print(f"{name} [{res['integrator']}, {res['wall_s']:.0f} s]: {cells}; paired "
              f"{pd['mean']:+.4f} +- {pd['sem']:.4f} (z {pd['z']:.1f}, {pd['positive']}/"
              f"{pd['n']} positive)")
    print(validation_markdown(out))
    if args.figures:
        validation_figures(out, Path(args.figures))
    print(decision_table(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
