r"""The report of a reproduction folder: ``summary.json``, ``report.md`` and ``figures/``.

:func:`write_report` reads every finished ``result.json`` under the folder
(:func:`load_results`) and writes ``summary.json`` (the numbers, with realisation counts
and uncertainties, and the claims of :mod:`nanogel_jax.analysis.claims`), ``report.md``
(the same as markdown tables) and ``figures/`` (each run's PNGs, with the rate sweeps
over all speeds and the constant-stress parts pooled per P). Uncertainties are the
standard error :math:`s/\sqrt n` over realisations, or the standard deviation :math:`s`
where a table says sd.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from .. import io
from ..analysis import statistics
from ..analysis.claims import (
    RATE_SWEEPS,
    STRETCHES,
    claims,
    fmt,
    paired_difference,
    pooled_weibull,
    rate_points,
    rate_sweeps,
    sigma_b_interval,
)

TIMINGS = "timings.json"  # each experiment's wall time, written as it ends
SUMMARY = "summary.json"
REPORT = "report.md"
HOLDS = {True: "yes", False: "no", None: "n/a"}  # a claim's verdict, as reported


def load_results(out: Path) -> dict:
    """Every finished ``result.json``, and the per-realisation records of the stretch."""
    from ..scenes.stretch_cli import records_by_P

    results = {}
    for folder in sorted(p for p in out.iterdir() if p.is_dir()):
        if (folder / io.RESULT).exists():
            results[folder.name] = io.read_json(folder / io.RESULT)
    for name in RATE_SWEEPS:
        if name in results:
            results[name]["end_strain"] = io.read_json(out / name / io.MANIFEST)[
                "options"]["max_strain"]
    for name in STRETCHES:
        if name in results:
            n_seeds = len(next(iter(results[name]["seeds"].values())))
            results[f"{name}_members"] = records_by_P(out / name, results[name]["P"], n_seeds)
    return results


def _commit_of(result: dict | None) -> str | None:
    """Source commit recorded in a result (``None``: not finished, or not recorded)."""
    return ((result or {}).get("versions") or {}).get("source_commit")


def _short_commit(commit: str | None) -> str:
    """The first 9 hex digits of a commit, marked ``+dirty`` where the tree was."""
    if not commit:
        return "not recorded"
    return commit[:9] + ("+dirty" if commit.endswith("+dirty") else "")


def write_report(out: Path, design: list, quick: bool) -> dict:
    """``summary.json``, ``report.md`` and ``figures/`` from the finished experiments of
    ``design`` (the :class:`~nanogel_jax.experiments.publication.Experiment` records of
    the full or, ``quick``, the quick variant; every one is listed, finished or not)."""
    results = load_results(out)
    timings = io.read_json(out / TIMINGS) if (out / TIMINGS).exists() else {}
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    for name in results:
        for png in sorted((out / name).glob("*.png")):
            shutil.copyfile(png, figures / f"{name}_{png.name}")
    sweeps = rate_sweeps(results)
    if len(sweeps) > 1:
        from .. import plotting

        plotting.save(plotting.rate_figure(_rate_curves(sweeps), units=sweeps[0].get("units",
                                                                               "intra")),
                   figures / "rate_sweeps.png")
    wb = pooled_weibull(results)
    if wb is not None and "parts" in wb:
        _pooled_weibull_figures(wb, figures, results[wb["parts"][0]].get("units", "intra"))
    summary = {"variant": "quick" if quick else "full", "versions": io.versions(),
               "experiments": {e.name: {"what": e.what, "finished": e.name in results,
                                        "wall_s": timings.get(e.name, {}).get("wall_s"),
                                        "source_commit": _commit_of(results.get(e.name))}
                               for e in design},
               "claims": claims(results), "tables": _tables(results)}
    io.write_json(out / SUMMARY, summary)
    (out / REPORT).write_text(_markdown(summary))
    print(f"[reproduce] wrote {out / REPORT}, {out / SUMMARY}, {figures}/")
    return summary


def _tables(results: dict) -> dict:
    """The numbers of the report's tables, per experiment: mean ± sem over realisations
    (``statistics.mean_sem``: mean, sem, n), or mean and sd for the preparation."""
    t = {}
    prep = results.get("preparation")
    if prep:
        t["preparation"] = {
            P: {k: _mean_sd(e[k]) for k in ("initial_bonds", "bonds_after",
                                              "surviving_fraction", "stable_fraction",
                                              "labile_saturation", "disconnected",
                                              "inter_row_bonds_initial", "inter_row_bonds")}
            for P, e in prep["per_P"].items()}
        t["preparation_info"] = {"sample": prep["sample"], "n": len(prep["seeds"]),
                                 "n_equilibrate": prep["n_equilibrate"]}
    for name in STRETCHES:
        st = results.get(name)
        if not st:
            continue
        t[name] = {P: {"fracture_strain": statistics.mean_sem(e["fracture_strain"]),
                       "n": len(e["fracture_strain"]),
                       "peak_stress": statistics.mean_sem(e["peak_stress"]),
                       "drag_at_peak": statistics.mean_sem(e["drag_at_peak"])}
                   for P, e in st["per_P"].items()}
        t[f"{name}_info"] = {"speed": st["speed"], "paired": st.get("paired", False),
                             "speed_label": st.get("unit_labels", {}).get("speed", "d/tau"),
                             "stress_normalisation": st["stress_normalisation"],
                             "end_strain": float(st["per_P"][next(iter(st["per_P"]))]
                                                 ["strain"][-1])}
        if st.get("paired"):
            t[f"{name}_paired_difference"] = paired_difference(st)
    wb = pooled_weibull(results)
    if wb:
        t["weibull"] = {P: {"sigma": e["sigma"], "n": e["n"], "p_break": e["p_break"],
                            "least_squares": _fit(e["least_squares"]),
                            "maximum_likelihood": _fit(e["maximum_likelihood"])}
                        for P, e in wb["per_P"].items()}
        t["weibull_info"] = {"horizon_steps": wb["horizon_steps"],
                             "stress_normalisation": wb["stress_normalisation"],
                             "experiments": wb.get("parts", ["weibull"])}
    sweeps = rate_sweeps(results)
    if sweeps:
        t["rate_sweep_units"] = sweeps[0].get("unit_labels", {}).get("speed", "d/tau")
        t["rate_sweep"] = {
            P: {f"{V:g}": {**dict(zip(("mean", "sem", "n_fractured"), statistics.mean_sem(e),
                                      strict=True)),
                           "n": len(e), "end_strain": end}
                for V, e, end in rate_points(sweeps, P)}
            for P in sweeps[0]["per_P"]}
    cal = {n: r for n, r in results.items() if n.startswith("calibration_kT")}
    if cal:
        t["calibration"] = {
            f"{r['params']['kT']:g}": {k: _mean_sd(e[k]) for k in (
                "surviving_fraction", "labile_saturation", "disconnected",
                "inter_row_bonds_initial", "inter_row_bonds")}
            for r in sorted(cal.values(), key=lambda r: r["params"]["kT"])
            for e in r["per_P"].values()}
    sens = {n.removeprefix("sensitivity_"): r for n, r in results.items()
            if n.startswith("sensitivity_")}
    if sens:
        t["sensitivity"] = {
            n: {P: statistics.mean_sem(e["fracture_strain"]) + (float(np.mean(e["peak_stress"])),)
                for P, e in r["per_P"].items()} | {"paired_difference": paired_difference(r)}
            for n, r in sens.items()}
    glsm = {n: r for n, r in results.items() if n.startswith("glsm_")}
    if glsm:
        t["glsm"] = {n: {k: r[k] for k in ("scene", "strain_relaxed", "strain_glassy",
                                           "relaxed_fraction", "tau_fit_over_tau_R")
                         if k in r} | ({"final_strain": r["strain"][-1]} if "strain" in r
                                       else {})
                     for n, r in glsm.items()}
    return t


def _pooled_weibull_figures(wb: dict, figures: Path, units: str) -> None:
    """``weibull_pooled.png`` (p_b(sigma) with the fitted law, and the probability plot)
    and ``sigma_b_pooled.png`` (sigma_b(P): maximum likelihood or a step's bracket, 95%),
    stresses labelled in the reading ``units`` of the constant-stress runs."""
    from .. import plotting

    per_P = {float(P): e for P, e in wb["per_P"].items()}
    plotting.save(plotting.weibull_figure(per_P, title=f"pooled: {' + '.join(wb['parts'])}, "
                                    f"horizon {wb['horizon_steps']} steps", units=units),
               figures / "weibull_pooled.png")
    iv = np.array([sigma_b_interval(e, e["maximum_likelihood"]) for e in per_P.values()])
    if np.isfinite(iv).all():
        plotting.save(plotting.sigma_b_figure(list(per_P), *iv.T, units=units),
                   figures / "sigma_b_pooled.png")


def _rate_curves(sweeps: list[dict]) -> dict[float, dict]:
    """eps_b(V) over several rate sweeps, per P, in the form of ``plotting.rate_figure``."""
    curves = {}
    for P in sweeps[0]["per_P"]:
        rows = rate_points(sweeps, P)
        ok = [np.isfinite(e) for _, e, _ in rows]
        curves[float(P)] = {
            "rate": [V for V, _, _ in rows], "end_strain": [x for _, _, x in rows],
            "fracture_strain": [e for _, e, _ in rows],
            "n_fractured": [int(f.sum()) for f in ok],
            "fracture_strain_mean": [np.mean(e[f]) if f.any() else np.nan
                                     for (_, e, _), f in zip(rows, ok, strict=True)],
            "fracture_strain_std": [np.std(e[f], ddof=1) if f.sum() > 1 else np.nan
                                    for (_, e, _), f in zip(rows, ok, strict=True)]}
    return curves


def _rate_cell(e: dict) -> str:
    """One speed of the rate table: mean ± sem (fractured/realisations), or a lower bound."""
    if e["n_fractured"] == 0 and e.get("end_strain") is not None:
        return f"> {e['end_strain']:g} (0/{e['n']})"
    return f"{fmt(e['mean'], e['sem'])} ({e['n_fractured']}/{e['n']})"


def _mean_sd(x) -> list[float]:
    """``[mean, sd]`` of ``x`` (:func:`~nanogel_jax.analysis.statistics.mean_sd`)."""
    return list(statistics.mean_sd(x)[:2])


def _fit(f: dict) -> dict:
    """The reported fields of a Weibull fit (``analysis.weibull``)."""
    return {k: f.get(k) for k in ("sigma_b", "sigma_b_ci95", "m", "m_ci95", "note")}


def _ci(ci) -> str:
    """A 95% interval as ``[low, high]``, empty where undefined."""
    if not ci or ci[0] is None or not np.all(np.isfinite(np.asarray(ci, float))):
        return ""
    return f"[{ci[0]:.3g}, {ci[1]:.3g}]"


def _table(title: str, header: list[str], rows: list[list], note: str = "") -> list[str]:
    """A markdown section: ``## title``, an optional note, and the table."""
    out = ["", f"## {title}", ""] + ([note, ""] if note else [])
    out += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return out + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]


def _markdown(summary: dict) -> str:
    """``report.md``: one table per experiment kind present, then the claims."""
    t = summary["tables"]
    quick = summary["variant"] == "quick"
    lines = [f"# Reproduction report ({summary['variant']})", "",
             f"Generated by `nanogel reproduce{' --quick' if quick else ''}`; numbers are "
             "mean ± standard error over realisations unless marked sd."]
    lines += _table("Experiments", ["experiment", "what", "finished", "wall s", "code"], [
        [n, e["what"], "yes" if e["finished"] else "no",
         "" if e["wall_s"] is None else e["wall_s"],
         _short_commit(e.get("source_commit")) if e["finished"] else ""]
        for n, e in summary["experiments"].items()])
    if "preparation" in t:
        i = t["preparation_info"]
        lines += _table(
            f"Preparation ({i['sample']}, {i['n']} seeds, {i['n_equilibrate']} equilibration "
            "steps; mean ± sd)",
            ["P", "initial bonds", "after", "surviving fraction", "P measured", "s",
             "inter-row bonds before -> after", "disconnected"],
            [[P, *(fmt(*e[k]) for k in ("initial_bonds", "bonds_after", "surviving_fraction",
                                         "stable_fraction", "labile_saturation")),
              f"{e['inter_row_bonds_initial'][0]:.1f} -> {e['inter_row_bonds'][0]:.1f}",
              fmt(e["disconnected"][0], digits=2)] for P, e in t["preparation"].items()])
    for name in STRETCHES:
        if name not in t:
            continue
        i = t[f"{name}_info"]
        lines += _table(
            f"Constant-velocity stretch ({name}: V = {i['speed']:g} {i['speed_label']}"
            f"{', paired seeds' if i['paired'] else ''}, to strain {i['end_strain']:.3g})",
            ["P", "fracture strain", "fractured", "peak stress", "drag at peak"],
            [[P, fmt(*e["fracture_strain"][:2]), f"{e['fracture_strain'][2]}/{e['n']}",
              fmt(*e["peak_stress"][:2]), fmt(*e["drag_at_peak"][:2])]
             for P, e in t[name].items()],
            note=f"Stress: {i['stress_normalisation']}. Fracture strain: mean over the "
                 "realisations that fractured.")
        if f"{name}_paired_difference" in t:
            d = t[f"{name}_paired_difference"]
            lines += ["", f"Paired difference eps_b(0.8) - eps_b(1): {fmt(d['mean'], d['sem'])}"
                      f" ({d['n_pairs']} pairs, z = {d['z']:.2f}; P = 0.8 members not "
                      f"fractured by the end, counted there: {d['n_censored_a']})."]
    if "weibull" in t:
        i = t["weibull_info"]
        rows = []
        for P, e in t["weibull"].items():
            ml, ls = e["maximum_likelihood"], e["least_squares"]
            n = sorted(set(np.atleast_1d(e["n"]).tolist()))
            rows.append([P, "/".join(str(k) for k in n),
                         ", ".join(f"{s:g}: {p:.2f}"
                                   for s, p in zip(e["sigma"], e["p_break"], strict=True)),
                         f"{fmt(ml['sigma_b'])} {_ci(ml['sigma_b_ci95'])}",
                         f"{fmt(ml['m'], digits=3)} {_ci(ml['m_ci95'])}",
                         fmt(ls["sigma_b"]), fmt(ls["m"], digits=3)])
        parts = i.get("experiments", ["weibull"])
        lines += _table(f"Constant stress (horizon {i['horizon_steps']} steps)",
                        ["P", "n per sigma", "p_b at sigma", "ML sigma_b (95% CI)",
                         "ML m (95% CI)", "LS sigma_b", "LS m"], rows,
                        note=f"Stress: {i['stress_normalisation']}."
                        + (f" Pooled per P over {' + '.join(parts)} (different seeds), "
                           "fits over the union." if len(parts) > 1 else ""))
    if "rate_sweep" in t:
        speeds = sorted({V for e in t["rate_sweep"].values() for V in e}, key=float)
        lines += _table(f"Fracture strain versus pulling speed V ({t['rate_sweep_units']}; "
                        "mean ± sem over the realisations that fractured, "
                        "fractured/realisations)",
                        ["P", *(f"V = {V}" for V in speeds)],
                        [[P, *(_rate_cell(e[V]) if V in e else "" for V in speeds)]
                         for P, e in t["rate_sweep"].items()])
    if "glsm" in t:
        lines += _table("Viscoelastic particles (gLSM)",
                        ["run", "scene", "final strain", "relaxed limit", "relaxed fraction",
                         "tau_fit / tau_R"],
                        [[n, e.get("scene", ""), *(fmt(e.get(k)) for k in (
                            "final_strain", "strain_relaxed", "relaxed_fraction",
                            "tau_fit_over_tau_R"))] for n, e in t["glsm"].items()])
    if "calibration" in t:
        lines += _table("Calibration of kT: preparation of the 8x10 sample (8 seeds, P = 0.8; "
                        "mean ± sd)",
                        ["kT", "surviving fraction", "s", "inter-row bonds before -> after",
                         "disconnected"],
                        [[kT, fmt(*e["surviving_fraction"]), fmt(*e["labile_saturation"]),
                          f"{e['inter_row_bonds_initial'][0]:.1f} -> "
                          f"{e['inter_row_bonds'][0]:.1f}", fmt(e["disconnected"][0], digits=2)]
                         for kT, e in t["calibration"].items()])
    if "sensitivity" in t:
        lines += _table("Sensitivity to the open points: 5x10 stretch at the default speed, "
                        "4 paired seeds",
                        ["variant", "eps_b P = 0.8", "eps_b P = 1", "paired difference",
                         "peak stress 0.8 / 1"],
                        [[n, f"{fmt(*e['0.8'][:2])} ({e['0.8'][2]})",
                          f"{fmt(*e['1'][:2])} ({e['1'][2]})",
                          fmt(e["paired_difference"]["mean"], e["paired_difference"]["sem"]),
                          f"{fmt(e['0.8'][3], digits=3)} / {fmt(e['1'][3], digits=3)}"]
                         for n, e in t["sensitivity"].items()])
    if summary["claims"]:
        lines += _table("Qualitative claims of docs/model.md s.4",
                        ["claim", "criterion", "measured", "holds"],
                        [[c["claim"], c["criterion"], c["measured"],
                          HOLDS[c["holds"]]]
                         for c in summary["claims"]])
    return "\n".join(lines) + "\n"
