r"""The open readings of the model put to the publication's experiments.

Plans (lists of :class:`~nanogel_jax.experiments.pull.PairedPull`, each into its own
folder under ``--out``, default ``docs/results/readings``, where the finished results
and the checkpoints of unfinished pulls are committed):

* ``validation``: the fast setting (explicit Euler, :math:`\Delta t = 0.04\tau`, float32)
  against the default (RK4, :math:`\Delta t = 0.01\tau`) on 8x10 samples at
  V = 3e-4, 1.67e-4 and 1e-4 d/tau, 8 paired seeds, P = 0.8 and 1 (the default pull at
  1.67e-4 to strain 0.25 only and at 1e-4 to 0.2, past the all-stable fracture).
  Criteria: the 95% interval of the relative difference of the mean fracture strain
  (paired by seed, at the common end strain) inside +-5%, and the mean stress below the
  yield strain within 2% of the peak stress (:func:`validation_table`).
* ``headline``: the publication's stretch on 12x15 samples at V = 1e-3 in each units
  reading (``intra``: 1e-3 d/tau; ``bond``: 1e-3 d/tau_bond = 1.67e-4 d/tau) and each
  chemistry (``pair``, ``any``), 8 paired seeds, P = 0.8 and 1, to strain 0.6. RK4
  where the budget allows; the ``bond`` reading's pulls use the fast setting where the
  validation passed at that speed.

Usage::

    nanogel readings run validation [--only NAME]
    nanogel readings report [--figures FOLDER]

(``python -m nanogel_jax.experiments.readings`` is the same).

Every pull resumes from its last chunk when rerun.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from .. import io
from ..analysis import statistics

PLANS = ("headline", "validation")

# the fast preset: Euler at 0.04 with the draws of the default's four steps
FAST = {"integrator": "euler", "dt": 0.04, "draw_substeps": 4}
# Euler at 0.04 drawing its own numbers (the fast setting of the earlier pulls)
FAST_OWN_DRAWS = {"integrator": "euler", "dt": 0.04}
DEFAULT = {"integrator": "rk4", "dt": 0.01}
FAST_SETTINGS = (FAST, FAST_OWN_DRAWS)
VALIDATION_SPEEDS = (3e-4, 1.67e-4, 1e-4)
# the default's pull at the slower speeds stops past the all-stable fracture (cost)
DEFAULT_END_STRAIN = {1.67e-4: 0.25, 1e-4: 0.2}
# further seed blocks of the validation, pooled with the plan's eight where finished
EXTRA_SEEDS = (tuple(range(8, 16)),)


def _seeds_suffix(seeds) -> str:
    return f"_seeds{seeds[0]}-{seeds[-1]}"


def _tag(setting):
    k = setting.get("draw_substeps", 1)
    return f"{setting['integrator']}{setting['dt']:g}" + (f"k{k}" if k > 1 else "")


def plans() -> dict:
    """``{plan: {name: PairedPull}}`` for the plans of :data:`PLANS`."""
    from .pull import PairedPull

    validation = {}
    for setting in (*FAST_SETTINGS, DEFAULT):
        for v in VALIDATION_SPEEDS:
            end = DEFAULT_END_STRAIN.get(v, 0.45) if setting is DEFAULT else 0.45
            validation[f"8x10_V{v:g}_{_tag(setting)}"] = PairedPull(
                8, 10, v, max_strain=end, **setting)
    for seeds in EXTRA_SEEDS:  # the preset against the default at the fastest speed
        for setting in (FAST, DEFAULT):
            v = VALIDATION_SPEEDS[0]
            validation[f"8x10_V{v:g}_{_tag(setting)}{_seeds_suffix(seeds)}"] = PairedPull(
                8, 10, v, max_strain=0.45, seeds=seeds, **setting)
    headline = {}
    for units in ("intra", "bond"):
        setting = DEFAULT if units == "intra" else FAST_OWN_DRAWS
        for chemistry in ("pair", "any"):
            headline[f"12x15_V1e-3{units}_{chemistry}_{_tag(setting)}"] = PairedPull(
                12, 15, 1e-3, units=units, chemistry=chemistry, max_strain=0.6, **setting)
    return {"validation": validation, "headline": headline}


def _relative_difference(fast, ref):
    """Mean of ``fast`` over mean of ``ref`` minus 1, with a 95% interval from the paired
    per-seed differences (delta method; Student t)."""
    from scipy import stats

    fast, ref = np.asarray(fast, float), np.asarray(ref, float)
    ok = np.isfinite(fast) & np.isfinite(ref)
    fast, ref = fast[ok], ref[ok]
    n = fast.size
    if n < 2:
        return float("nan"), (float("nan"), float("nan")), n
    m = ref.mean()
    rel = fast.mean() / m - 1.0
    d = (fast - ref) / m
    half = stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n)
    return float(rel), (float(rel - half), float(rel + half)), n


TOLERANCE = 0.05  # fracture strain: relative difference of the means
STRESS_TOLERANCE = 0.02  # mean stress below yield, over the peak


def fracture_verdict(ci) -> str:
    """``passes`` when the 95% interval of the relative difference lies inside
    +-:data:`TOLERANCE`, ``fails`` when it lies wholly outside, else ``unresolved``
    (the interval straddles a bound: more seeds would decide)."""
    lo, hi = ci
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "unresolved"
    if -TOLERANCE <= lo and hi <= TOLERANCE:
        return "passes"
    if lo > TOLERANCE or hi < -TOLERANCE:
        return "fails"
    return "unresolved"


def stress_verdict(fast, ref, below) -> tuple[str, float, float]:
    """The mean stress below yield, fast against default, per member ``(n, records)``.

    ``passes`` when the largest difference of the mean curves is within
    :data:`STRESS_TOLERANCE` of the default's peak; ``fails`` when at some record the
    difference exceeds it by more than 3 standard errors of the paired difference (the
    kinetic draws differ, so part of a difference is sampling noise; 3, not 2, as the
    largest of many records is tested); else ``unresolved``. Returns the verdict, the
    largest difference over the peak, and that difference in standard errors.
    """
    peak = float(np.max(np.asarray(ref, float).mean(axis=0)))  # of the whole mean curve
    fast, ref = np.asarray(fast, float)[:, below], np.asarray(ref, float)[:, below]
    if fast.size == 0:
        return "unresolved", float("nan"), float("nan")
    d = fast - ref
    dm = np.abs(d.mean(axis=0))
    se = d.std(axis=0, ddof=1) / math.sqrt(d.shape[0])
    i = int(np.argmax(dm))
    err, z = float(dm[i] / peak), float(dm[i] / se[i]) if se[i] > 0 else float("inf")
    if err <= STRESS_TOLERANCE:
        return "passes", err, z
    if np.any(dm - 3 * se > STRESS_TOLERANCE * peak):
        return "fails", err, z
    return "unresolved", err, z


def _blocks(folder: Path, v: float, settings) -> list[list[tuple[dict, dict]]]:
    """The seed blocks at speed ``v`` finished under every one of ``settings``: per block
    ``[(result, records) per setting]``, the plan's seeds first, then the extra ones
    (:data:`EXTRA_SEEDS`)."""
    out = []
    for suffix in ("", *(_seeds_suffix(s) for s in EXTRA_SEEDS)):
        paths = [folder / f"8x10_V{v:g}_{_tag(s)}{suffix}" for s in settings]
        if all((p / io.RESULT).exists() for p in paths):
            block = []
            for p in paths:
                with np.load(p / "records.npz") as data:
                    block.append((io.read_json(p / io.RESULT), {k: data[k] for k in data.files}))
            out.append(block)
    return out


def _of_P(result: dict, records: dict, k: int) -> dict:
    """Records of the ``k``-th P's members (``member = i_P * n_seeds + i_seed``)."""
    n = len(result["experiment"]["seeds"])
    return {name: np.asarray(x)[k * n:(k + 1) * n] for name, x in records.items()}


def _pooled(blocks, i: int, P: float, k: int, end: float) -> tuple[np.ndarray, dict]:
    """Setting ``i``'s fracture strains of ``P`` over all blocks (censored at ``end``)
    and its records, truncated to the fewest records of any block and setting."""
    m = min(r[1]["stress"].shape[1] for b in blocks for r in b)
    eps = np.concatenate([_censored(b[i][0], P, end) for b in blocks])
    parts = [_of_P(*b[i], k) for b in blocks]
    return eps, {name: np.concatenate([q[name][:, :m] if np.ndim(q[name]) == 2 else q[name]
                                       for q in parts]) for name in parts[0]}


def validation_table(folder: Path) -> list[dict]:
    """One row per fast setting, speed and P: the fast setting against the default.

    Fracture strains are compared at the common end strain of the two pulls (a member
    unfractured by then counts at it), so a default pull stopped early (cost) still
    checks the fast one up to its end. The seeds of every block finished under both
    settings are pooled (the plan's eight, then those of :data:`EXTRA_SEEDS`). Under
    its own draws the fast pull fires its kinetic events with other random numbers
    than the default, and even with the default's draws (the preset) two trajectories
    part once an event falls differently, so where bonds break before yield or
    realisations heal the comparison is statistical: each verdict says ``unresolved``
    when the seeds cannot decide it (:func:`fracture_verdict`, :func:`stress_verdict`).
    Each row also gives the claim-3 statistic (paired difference P = 0.8 minus P = 1)
    under both settings.
    """
    from ..scenes.stretch import summarise

    rows = []
    for setting, v in ((s, v) for s in FAST_SETTINGS for v in VALIDATION_SPEEDS):
        blocks = _blocks(folder, v, (setting, DEFAULT))
        if not blocks:
            continue
        rf = blocks[0][0][0]
        end_of = [[float(r[1]["strain"][:, -1].max()) for r in b] for b in blocks]
        claim_end = min(min(e) for e in end_of)
        claim = [_paired_at_pooled(blocks, i, claim_end) for i in (0, 1)]
        for k, P in enumerate(rf["experiment"]["P"]):
            end = min(float(min(_of_P(*r, k)["strain"][:, -1].max() for r in b))
                      for b in blocks)
            (eps_f, ra), (eps_r, rb) = (_pooled(blocks, i, P, k, end) for i in (0, 1))
            rel, ci, n = _relative_difference(eps_f, eps_r)
            y = float(np.nanmin(np.concatenate(
                [b[1][0]["per_P"][f"{P:g}"]["yield_strain"] for b in blocks]).astype(float)))
            # the strain of each record over the members still pulled there
            below = summarise(ra)["strain"] < y
            s_verdict, stress_err, stress_z = stress_verdict(ra["stress"], rb["stress"], below)
            f_verdict = fracture_verdict(ci)
            rows.append({"V": v, "P": P, "draws": _draws(setting), "n_paired": n,
                         "compared_to_strain": end,
                         "eps_b_fast": float(eps_f.mean()), "eps_b_default": float(eps_r.mean()),
                         "relative_difference": rel, "ci95": ci, "fracture_strain": f_verdict,
                         "stress_error_below_yield": stress_err, "stress_error_z": stress_z,
                         "stress_below_yield": s_verdict,
                         "passes": bool(f_verdict == s_verdict == "passes"),
                         "claim_3_to_strain": claim_end, "claim_3_fast": claim[0],
                         "claim_3_default": claim[1],
                         "wall_s": [sum(b[i][0]["wall_s"] for b in blocks) for i in (0, 1)]})
    return rows


def _draws(setting: dict) -> str:
    """``shared`` where the fast pull fires its events with the default's random
    numbers (``draw_substeps``), ``own`` where it draws its own."""
    return "shared" if setting.get("draw_substeps", 1) > 1 else "own"


def _censored(result: dict, P: float, end: float) -> np.ndarray:
    """Fracture strains of ``P``'s members, one unfractured by ``end`` counted at it."""
    eps = np.asarray(result["per_P"][f"{P:g}"]["fracture_strain"], float)
    return np.minimum(np.nan_to_num(eps, nan=np.inf), end)


def _paired_at_pooled(blocks, i: int, end: float) -> list[float]:
    """Claim 3's paired difference eps_b(0.8) - eps_b(1) under setting ``i`` over all
    blocks, mean and standard error, with every fracture strain censored at ``end`` (a
    lower bound where members outlast it)."""
    a, b = (np.concatenate([_censored(blk[i][0], P, end) for blk in blocks])
            for P in (0.8, 1.0))
    d = statistics.paired(a, b)
    return [d["mean"], d["sem"]]


def validation_markdown(folder: Path) -> str:
    """Markdown of :func:`validation_table`."""
    rows = ["| fast draws | V (d/tau) | P | eps_b fast / default (to strain) | relative "
            "difference, 95% interval | fracture strain | stress below yield: largest "
            "difference / peak (standard errors) | stress | claim 3 fast / default (to "
            "strain) | wall fast / default |",
            "|---" * 10 + "|"]
    for r in validation_table(folder):
        rows.append(
            f"| {r['draws']} | {r['V']:g} | {r['P']:g} | {r['eps_b_fast']:.3f} / "
            f"{r['eps_b_default']:.3f} "
            f"({r['compared_to_strain']:.2f}) | {100 * r['relative_difference']:+.1f}% "
            f"[{100 * r['ci95'][0]:+.1f}%, {100 * r['ci95'][1]:+.1f}%] | "
            f"{r['fracture_strain']} | {100 * r['stress_error_below_yield']:.1f}% "
            f"({r['stress_error_z']:.1f}) | {r['stress_below_yield']} | "
            f"{r['claim_3_fast'][0]:+.3f} +- {r['claim_3_fast'][1]:.3f} / "
            f"{r['claim_3_default'][0]:+.3f} +- {r['claim_3_default'][1]:.3f} "
            f"({r['claim_3_to_strain']:.2f}) | "
            f"{r['wall_s'][0] / 60:.0f} / {r['wall_s'][1] / 60:.0f} min |")
    return "\n".join(rows)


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


def _add_arguments(ap: argparse.ArgumentParser) -> None:
    sub = ap.add_subparsers(dest="action", required=True)
    r = sub.add_parser("run", help="run (or resume) a plan's pulls")
    r.add_argument("plan", choices=PLANS)
    r.add_argument("--only", action="append", help="run only these names (repeatable)")
    r.add_argument("--out", default="docs/results/readings", help="folder of the pulls' folders")
    r.add_argument("--progress", action="store_true", help="a progress bar per pull")
    s = sub.add_parser("report", help="print the finished pulls, the validation table and "
                       "the decision table; draw each pull's figure")
    s.add_argument("--out", default="docs/results/readings", help="folder of the pulls' folders")
    s.add_argument("--figures", help="folder for one PNG per finished pull")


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
    if args.action == "run":
        todo = plans()[args.plan]
        unknown = set(args.only or ()) - set(todo)
        if unknown:
            raise ValueError(f"--only: unknown names {sorted(unknown)}; plan {args.plan!r} "
                             f"has {sorted(todo)}")
        for name, exp in todo.items():
            if args.only and name not in args.only:
                continue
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
    print(decision_table(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
