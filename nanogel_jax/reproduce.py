r"""``nanogel reproduce``: the publication's experiments (docs/model.md s.3-5) with the defaults.

One run folder per experiment under ``--out``; each experiment is an ordinary
``nanogel`` subcommand (``stretch``, ``weibull``, ``rate-sweep``, ``glsm-*``) run with
the documented defaults, plus the preparation statistics computed here. Nothing is
tuned per experiment: the only options passed are the sample, the swept values, the
realisation counts and the horizons, listed in :func:`experiments`.

Resumable: a finished experiment (its ``result.json`` exists) is skipped, an
interrupted one is continued with the subcommand's ``--resume`` (its finished parts are
read back). Each experiment's wall time is written to ``timings.json`` when it ends.
Finally :func:`write_report` collects every ``result.json`` into ``summary.json``
(numbers, with realisation counts and uncertainties), ``report.md`` (the tables) and
``figures/`` (the PNGs), and evaluates the qualitative claims of docs/model.md s.4 that the
data can check (:func:`claims`).

Speeds and stresses are stated in the default units reading (``bond``: d/tau_bond,
sigma/kappa_bond; docs/model.md, Units). The pulls run with the fast preset (explicit
Euler, dt = 0.04 tau, prepared with RK4; ``nanogel_jax/presets.py``), the constant-stress
runs with the default RK4. ``--quick`` is the 8x10 variant with fewer realisations; the
full design is reduced where it must be (stated in ``docs/reproduction.md``): the rate
sweep runs on the 8x10 sample, with fewer realisations at the two slowest speeds.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from . import io
from .analysis import statistics

TIMINGS = "timings.json"
SUMMARY = "summary.json"
REPORT = "report.md"


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment: a ``nanogel`` subcommand with its options (no ``--out``)."""

    name: str
    what: str
    argv: tuple[str, ...]
    resumable: bool = True  # the subcommand takes --resume (the network scenes)


def _sample(rows: int, cols: int) -> tuple[str, ...]:
    return ("--rows", str(rows), "--cols", str(cols))


def _many(flag: str, values) -> tuple[str, ...]:
    return tuple(x for v in values for x in (flag, f"{v:g}"))


SIGMA_B_P = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
RATES_FAST = (1e-2, 3e-3, 1e-3)
RATES_SLOW = (3e-4, 1e-4)
STRETCHES = ("stretch",)  # the paired stretch experiments
RATE_SWEEPS = ("rate_sweep", "rate_sweep_slow")
HOLDS = {True: "yes", False: "no", None: "n/a"}  # a claim's verdict, as reported
WEIBULLS = ("weibull", "weibull_fine")  # constant-stress parts, pooled in the report
# sigma/kappa_bond (0.085 .. 0.0975 kappa)
WEIBULL_FINE_STRESS = (0.51, 0.525, 0.555, 0.57, 0.585)
QUICK_STRETCH_SEEDS = 12
QUICK_STRETCH_SPEED = 2e-3  # d/tau_bond = 3.3e-4 d/tau
PULL_MAX_STRAIN = "0.45"  # rate sweeps and the quick stretch: past the healed threads
FAST = ("--preset", "fast")


def experiments(quick: bool = False) -> list[Experiment]:
    """The experiments of the full reproduction, or of its ``--quick`` variant."""
    if quick:
        s = _sample(8, 10)
        return [
            Experiment("preparation", "preparation statistics, 8x10, 8 seeds",
                       ("preparation", *s, "--seeds", "8", "--P", "0.8", "--P", "1.0")),
            # 12 pairs: at 3e-4 d/tau on 8x10 the paired difference is 0.17 with a spread
            # of 0.11 per pair (docs/reproduction.md), about 5 standard errors at 12 pairs
            Experiment("stretch", f"stretch 8x10 at V = {QUICK_STRETCH_SPEED:g} d/tau_bond, "
                       f"P = 0.8 and 1.0 paired, {QUICK_STRETCH_SEEDS} seeds, fast preset",
                       ("stretch", *s, "--P", "0.8", "--P", "1.0", "--seeds",
                        str(QUICK_STRETCH_SEEDS), "--paired", "--speed",
                        f"{QUICK_STRETCH_SPEED:g}", "--max-strain", PULL_MAX_STRAIN, *FAST)),
            Experiment("weibull", "p_b(sigma) at P = 0.8 and 1.0, 8x10, 4 seeds",
                       ("weibull", *s, "--P", "0.8", "--P", "1.0", "--seeds", "4",
                        *_many("--stress", (0.36, 0.45, 0.54, 0.63, 0.72)))),
            Experiment("rate_sweep", "fracture strain at V = 1e-2, 4e-3 d/tau_bond, 8x10, "
                       "2 seeds, fast preset",
                       ("rate-sweep", *s, "--P", "0.8", "--P", "1.0", "--seeds", "2",
                        *_many("--speed", (1e-2, 4e-3)), "--max-strain", PULL_MAX_STRAIN,
                        *FAST)),
            *_glsm_experiments(),
        ]
    s = _sample(12, 15)
    r = _sample(8, 10)
    return [
        Experiment("preparation", "preparation statistics, 12x15, 8 seeds",
                   ("preparation", *s, "--seeds", "8", "--P", "0.8", "--P", "1.0")),
        Experiment("stretch", "stretch 12x15 at V = 1e-3 d/tau_bond, P = 0.8 and 1.0 "
                   "paired, 8 seeds, fast preset",
                   ("stretch", *s, "--P", "0.8", "--P", "1.0", "--seeds", "8", "--paired",
                    *FAST)),
        Experiment("weibull", "p_b(sigma) (10 stresses) and sigma_b(P), 12x15, 8 seeds",
                   ("weibull", *s, *_many("--P", SIGMA_B_P), "--seeds", "8")),
        # on 12x15 every P broke between sigma = 0.54 and 0.60 kappa_bond: a finer grid
        # about that step, with seeds of its own, pooled with `weibull` per P in the report
        Experiment("weibull_fine", "p_b(sigma) at 5 more stresses, 0.51 .. 0.585 "
                   "kappa_bond, 12x15, 8 seeds",
                   ("weibull", *s, *_many("--P", SIGMA_B_P), "--seeds", "8", "--seed0", "5000",
                    *_many("--stress", WEIBULL_FINE_STRESS))),
        Experiment("rate_sweep", "fracture strain, V = 1e-2 .. 1e-3 d/tau_bond, 8x10, "
                   "4 seeds, fast preset",
                   ("rate-sweep", *r, "--P", "0.8", "--P", "1.0", "--seeds", "4",
                    *_many("--speed", RATES_FAST), "--max-strain", PULL_MAX_STRAIN, *FAST)),
        Experiment("rate_sweep_slow", "fracture strain, V = 3e-4, 1e-4 d/tau_bond, 8x10, "
                   "2 seeds, fast preset",
                   ("rate-sweep", *r, "--P", "0.8", "--P", "1.0", "--seeds", "2",
                    "--seed0", "1000", *_many("--speed", RATES_SLOW), "--max-strain",
                    PULL_MAX_STRAIN, *FAST)),
        *_glsm_experiments(),
        *_calibration_experiments(),
        *_sensitivity_experiments(),
    ]


CALIBRATION_KT = (1.5e-4, 2.0e-4, 2.5e-4, 2.8e-4, 3.1e-4, 3.5e-4, 4.0e-4)


def _calibration_experiments() -> list[Experiment]:
    """Preparation of the 8x10 sample over kT: the lower edge of the usable window."""
    return [Experiment(f"calibration_kT{kT:g}", f"preparation at kT = {kT:g}, 8x10, 8 seeds",
                       ("preparation", *_sample(8, 10), "--seeds", "8", "--P", "0.8",
                        "--kT", f"{kT:g}"))
            for kT in CALIBRATION_KT]


# Open points of docs/model.md, each flipped alone from the defaults (docs/reproduction.md).
SENSITIVITY = {
    "default": (),
    "valence_counts_intra": ("--valence-counts-intra",),
    "pick_order_random": ("--pick-order", "random"),
    "scheme_published": ("--scheme", "published"),
    "excluded_volume": ("--excluded-volume",),
    "kT_2.5e-4": ("--kT", "2.5e-4"),
    "kT_3.1e-4": ("--kT", "3.1e-4"),
}


def _sensitivity_experiments() -> list[Experiment]:
    """A short paired stretch of the 5x10 sample for each open-point variant."""
    return [Experiment(f"sensitivity_{name}", f"stretch 5x10, {name.replace('_', ' ')}, "
                       "4 paired seeds, fast preset",
                       ("stretch", *_sample(5, 10), "--P", "0.8", "--P", "1.0", "--seeds",
                        "4", "--paired", *FAST, *flags))
            for name, flags in SENSITIVITY.items()]


def _glsm_experiments() -> list[Experiment]:
    return [
        Experiment(f"glsm_{cmd.split('-')[1]}_{mode}", f"gLSM {cmd.split('-')[1]}, {mode}",
                   (cmd, "--mode", mode), resumable=False)
        for cmd in ("glsm-creep", "glsm-hexagon", "glsm-relax") for mode in ("shear", "bulk")
    ]


# --- preparation statistics (the one experiment that is not a scene) --------------------


def preparation_stats(args) -> int:
    """``nanogel preparation``: bonds surviving the equilibration, P and s after it."""
    import jax

    from .cli_core import model_and_params, vars_for_manifest
    from .model import init_state, stack_states
    from .observables import get as observable
    from .scenes.cli import _check_params
    from .scenes.samples import check_seeds, notch_option
    from . import simulate
    from .scenes.prepare import (default_equilibration_steps, default_notch,
                                 finish_preparation, unloaded)
    from .state import bond_counts

    model, params = model_and_params(args)
    Ps = list(args.P) if args.P else [params.P]
    seeds = [args.seed0 + o for o in check_seeds(args)]
    _check_params(params, P=Ps)
    folder = io.open_run_folder(args.out or "runs/preparation", "preparation",
                                vars_for_manifest(args), resume=args.resume,
                                overwrite=args.overwrite)
    initial = stack_states([init_state(model, s) for s in seeds])
    n0 = np.asarray(bond_counts(initial.bonds)["total"])
    inter_row0 = _inter_row_bonds(model, initial)
    # prepare() split in its two halves: the equilibration does not depend on P (every
    # bond is labile until the types are drawn), so it runs once for all P.
    n_eq = (default_equilibration_steps(model) if args.n_equilibrate is None
            else args.n_equilibrate)
    notch = default_notch(model) if notch_option(args) is None else notch_option(args)
    free = unloaded(model)
    equilibrated = simulate.run(free, initial, params, n_eq)[0] if n_eq else initial
    per_P = {}
    for P in Ps:
        p = params.replace(P=P)
        state = finish_preparation(model, equilibrated, p, notch)
        counts = {k: np.asarray(v) for k, v in bond_counts(state.bonds).items()}
        obs = observable(("labile_saturation", "stable_fraction", "fractured"))
        per_member = {k: np.asarray(jax.vmap(lambda st, f=f: f(model, st, p))(state))
                      for k, f in obs.items()}
        sat, frac, apart = (per_member[k] for k in obs)
        inter_row = _inter_row_bonds(model, state)
        per_P[f"{P:g}"] = {
            "initial_bonds": n0, "bonds_after": counts["total"],
            "surviving_fraction": counts["total"] / n0, "stable": counts["stable"],
            "labile": counts["labile"], "stable_fraction": frac, "labile_saturation": sat,
            "disconnected": apart, "inter_row_bonds": inter_row,
            "inter_row_bonds_initial": inter_row0,
        }
    result = {"command": "preparation", "versions": io.versions(), "params": params.to_dict(),
              "sample": f"{model.topology.rows}x{model.topology.cols}", "seeds": seeds,
              "n_equilibrate": n_eq,
              "per_P": {P: {k: np.asarray(v).tolist() for k, v in e.items()}
                        for P, e in per_P.items()}}
    io.write_json(folder / io.RESULT, result)
    for P, e in per_P.items():
        print(f"P = {P}: {np.mean(e['initial_bonds']):.1f} initial bonds, "
              f"{np.mean(e['surviving_fraction']):.3f} survive {n_eq} steps; P measured "
              f"{np.mean(e['stable_fraction']):.3f}, saturation "
              f"{np.mean(e['labile_saturation']):.3f}; inter-row bonds "
              f"{np.mean(e['inter_row_bonds_initial']):.1f} -> {np.mean(e['inter_row_bonds']):.1f};"
              f" {int(np.sum(e['disconnected']))}/{len(seeds)} disconnected (no bonded path "
              "between the edges)")
    return 0


def _inter_row_bonds(model, state) -> np.ndarray:
    """Connected bonds joining units of different rows, per realisation (rows fall apart
    into chains when these break)."""
    from .lattice import N_PERIM

    cols = model.topology.cols
    row_i = np.asarray(state.bonds.i) // N_PERIM // cols
    row_j = np.asarray(state.bonds.j) // N_PERIM // cols
    connected = np.asarray(state.bonds.connected())
    return np.sum(connected & (row_i != row_j), axis=-1)


# --- the runner --------------------------------------------------------------------------


def _run_one(exp: Experiment, folder: Path, progress: bool) -> float:
    """Run (or continue) one experiment into ``folder``; returns its wall time in s."""
    from . import cli

    argv = [*exp.argv, "--out", str(folder)]
    if exp.resumable:
        if not progress:
            argv.append("--no-progress")
        if (folder / io.MANIFEST).exists():
            argv.append("--resume")
    elif folder.exists():  # the gLSM scenes take seconds: start them again
        shutil.rmtree(folder)
    t0 = time.perf_counter()
    code = cli.main(argv)
    if code:
        raise RuntimeError(f"experiment {exp.name} failed (nanogel {' '.join(argv)}: exit {code})")
    return time.perf_counter() - t0


def run_all(out: Path, quick: bool, only: list[str] | None = None, progress: bool = True):
    """Run every experiment not yet finished in ``out``; then write the report."""
    exps = experiments(quick)
    names = [e.name for e in exps]
    for n in only or []:
        if n not in names:
            raise ValueError(f"--only: unknown experiment {n!r}; choose from {names}")
    out.mkdir(parents=True, exist_ok=True)
    timings = io.read_json(out / TIMINGS) if (out / TIMINGS).exists() else {}
    for exp in exps:
        if only and exp.name not in only:
            continue
        folder = out / exp.name
        if (folder / io.RESULT).exists():
            print(f"[reproduce] {exp.name}: done ({timings.get(exp.name, {}).get('wall_s', '?')}"
                  " s), skipped")
            continue
        print(f"[reproduce] {exp.name}: {exp.what}", flush=True)
        resumed = (folder / io.MANIFEST).exists()
        wall = _run_one(exp, folder, progress)
        # read again: another `nanogel reproduce --only ...` may share the folder
        timings = io.read_json(out / TIMINGS) if (out / TIMINGS).exists() else {}
        timings[exp.name] = {"what": exp.what, "argv": list(exp.argv),
                             "wall_s": round(wall, 1), "resumed": resumed}
        io.write_json(out / TIMINGS, timings)
    return write_report(out, quick)


# --- the report --------------------------------------------------------------------------


def _fmt(m, e=None, digits=4):
    if m is None or not np.isfinite(m):
        return "n/a"
    return f"{m:.{digits}g}" if e is None or not np.isfinite(e) else f"{m:.{digits}g} ± {e:.2g}"


def paired_difference(stretch: dict, a: str = "0.8", b: str = "1") -> dict:
    """Paired fracture-strain difference eps_b(P=a) - eps_b(P=b) over shared seeds.

    A P = ``a`` member not fractured by the end of the pull counts at the strain it
    reached, a lower bound of its fracture strain, so the difference stays a lower bound
    (``n_censored_a``). A pair whose P = ``b`` member did not fracture has no such bound
    and is left out (``n_left_out``); :func:`claims` then does not call the claim shown.
    """
    ea = np.asarray(stretch["per_P"][a]["fracture_strain"], float)
    eb = np.asarray(stretch["per_P"][b]["fracture_strain"], float)
    end = float(np.asarray(stretch["per_P"][a]["strain"], float)[-1])
    censored_a = ~np.isfinite(ea)
    ok = np.isfinite(eb)
    d = np.where(censored_a, end, ea)[ok] - eb[ok]
    mean, sem, n = statistics.mean_sem(d)
    return {"mean": mean, "sem": sem, "n_pairs": n, "n_left_out": int((~ok).sum()),
            "n_censored_a": int((censored_a & ok).sum()), "end_strain": end,
            "z": mean / sem if sem and np.isfinite(sem) and sem > 0 else math.nan}


def claims(results: dict) -> list[dict]:
    """The qualitative claims of docs/model.md s.4 the data can check, each with its numbers.

    ``results``: experiment name -> its ``result.json``; ``"stretch_members"``: P -> the
    per-realisation stretch records (the run folder's parts).

    Every entry: ``claim``, ``measured`` (text), ``holds`` (True / False / None when the
    experiment is missing) and ``criterion``.
    """
    out = []
    for name in STRETCHES:
        st = results.get(name)
        if st is None or not st.get("paired"):
            continue
        d = paired_difference(st)
        speed_label = st.get("unit_labels", {}).get("speed", "d/tau")
        at = "" if name == "stretch" else f" at V = {st['speed']:g} {speed_label}"
        out.append({
            "claim": "the dual-crosslinked sample (P = 0.8) fractures at a larger strain than "
                     f"the all-stable one (P = 1){at}",
            "experiment": name,
            "criterion": "paired difference eps_b(0.8) - eps_b(1) > 3 standard errors",
            "measured": f"{_fmt(d['mean'])} ± {_fmt(d['sem'], digits=2)} (sem, "
                        f"{d['n_pairs']} pairs; not fractured by the end: "
                        f"{d['n_censored_a']} at P = 0.8, counted at the end strain, "
                        f"{d['n_left_out']} at P = 1, left out)",
            "holds": bool(np.isfinite(d["z"]) and d["z"] > 3 and d["n_left_out"] == 0)})
        members = results.get(f"{name}_members", {}).get("0.8")
        found = [_stable_fraction_falls(members)] if members is not None else []
        for c in [*found, _coincide_below_yield(st)]:
            out.append(c | {"claim": c["claim"] + at, "experiment": name})
    sweeps = _sweeps(results)
    if sweeps and len({V for rs in sweeps for V in rs["rate"]}) >= 3:
        for P in sweeps[0]["per_P"]:
            out.append(_rate_maximum(sweeps, P))
    wb = pooled_weibull(results)
    if wb is not None and "sigma_b_of_P" in wb and len(wb["P"]) > 2:
        out.append(_strength_maximum(wb))
    return out


def pooled_weibull(results: dict) -> dict | None:
    """The constant-stress parts (``WEIBULLS``) pooled per P and refitted.

    The parts draw different seeds, so their realisations are independent and one P's
    p_b(sigma) is the union of its stresses (counts added where a stress repeats); the
    least-squares and maximum-likelihood fits and sigma_b(P) are redone over the union.
    ``None`` when no part has finished; a single part is returned as it is.
    """
    from .analysis import weibull

    parts = [n for n in WEIBULLS if n in results]
    if len(parts) < 2:
        return results[parts[0]] if parts else None
    first = results[parts[0]]
    for n in parts[1:]:
        for key in ("horizon_steps", "P"):
            if results[n][key] != first[key]:
                raise ValueError(f"cannot pool {parts[0]} and {n}: {key} "
                                 f"{first[key]} != {results[n][key]}")
    per_P = {}
    for P in first["per_P"]:
        broken, total = {}, {}
        for n in parts:
            e = results[n]["per_P"][P]
            for sigma, k in zip(e["sigma"], e["n_broken"]):
                broken[sigma] = broken.get(sigma, 0) + int(k)
                total[sigma] = total.get(sigma, 0) + int(e["n"])
        sigma = sorted(broken)
        k = np.array([broken[s] for s in sigma])
        n = np.array([total[s] for s in sigma])
        per_P[P] = {"sigma": sigma, "n": n.tolist(), "n_broken": k.tolist(),
                    "p_break": (k / n).tolist(),
                    "least_squares": weibull.fit_least_squares(sigma, k / n),
                    "maximum_likelihood": weibull.fit_maximum_likelihood(sigma, k, n)}
    ml = [per_P[f"{P:g}"]["maximum_likelihood"] for P in first["P"]]
    return {"P": first["P"], "per_P": per_P, "horizon_steps": first["horizon_steps"],
            "stress_normalisation": first["stress_normalisation"], "parts": parts,
            "sigma_b_of_P": {"P": first["P"], "sigma_b": [m["sigma_b"] for m in ml],
                             "sigma_b_ci95": [m["sigma_b_ci95"] for m in ml]}}


def sigma_b_interval(entry: dict, ml: dict) -> tuple[float, float, float]:
    """``(estimate, low, high)`` of one P's sigma_b: the maximum-likelihood fit with its 95%
    interval, or, where the data are a step (none broke at one stress, all at the next),
    the bracket between those stresses and its middle."""
    if ml.get("sigma_b") is not None and np.isfinite(ml["sigma_b"]):
        lo, hi = ml["sigma_b_ci95"]
        return float(ml["sigma_b"]), float(lo), float(hi)
    sigma, p = np.asarray(entry["sigma"], float), np.asarray(entry["p_break"], float)
    none, every = sigma[p == 0], sigma[p == 1]
    if none.size and every.size and none.max() < every.min():
        lo, hi = float(none.max()), float(every.min())
        return 0.5 * (lo + hi), lo, hi
    return math.nan, math.nan, math.nan


def _strength_maximum(wb: dict) -> dict:
    """Does sigma_b(P) peak at an interior P, clearly above both ends?"""
    Ps = [f"{P:g}" for P in wb["P"]]
    iv = [sigma_b_interval(wb["per_P"][P], wb["per_P"][P]["maximum_likelihood"]) for P in Ps]
    est = np.array([e for e, _, _ in iv])
    holds = None
    if np.isfinite(est).all():
        k = int(np.argmax(est))
        ends_high = max(iv[0][2], iv[-1][2])
        holds = bool(0 < k < len(Ps) - 1 and iv[k][1] > ends_high)
    return {"claim": "sigma_b(P) has a maximum at an intermediate P below 1",
            "criterion": "the largest sigma_b (maximum likelihood, or the middle of a "
                         "step's bracket) is at an interior P and its 95% interval lies "
                         "above both ends'",
            "measured": ", ".join(f"P {P}: {_fmt(e)} [{_fmt(lo, digits=3)}, "
                                  f"{_fmt(hi, digits=3)}]" for P, (e, lo, hi) in zip(Ps, iv)),
            "holds": holds}


def _sweeps(results: dict) -> list[dict]:
    """The finished rate sweeps (fast and slow part)."""
    return [results[n] for n in RATE_SWEEPS if n in results]


def _rate_points(sweeps: list[dict], P: str) -> list[tuple[float, np.ndarray, float]]:
    """``(V, fracture strains, end strain)`` of one P over every sweep, by speed."""
    return sorted(((float(V), np.asarray(e, float), rs["end_strain"]) for rs in sweeps
                   for V, e in zip(rs["rate"], rs["per_P"][P]["fracture_strain"])),
                  key=lambda row: row[0])


def _rate_maximum(sweeps: list[dict], P: str) -> dict:
    """Does eps_b(V) of one P peak at an interior speed, clearly above both ends?

    ``sweeps``: rate-sweep results, each with ``"end_strain"`` (its ``--max-strain``). A
    realisation not fractured by the end counts there, a lower bound; the slowest speed
    must then have fractured in full, or its eps_b is only bounded from below.
    """
    per_V = {V: (np.where(np.isfinite(e), e, end), int((~np.isfinite(e)).sum()))
             for V, e, end in _rate_points(sweeps, P)}
    Vs = sorted(per_V)
    stats = [statistics.mean_sem(per_V[V][0]) for V in Vs]
    mean = np.array([m for m, _, _ in stats])
    sem = np.array([e if np.isfinite(e) else 0.0 for _, e, _ in stats])
    k = int(np.argmax(mean))
    holds = None
    if len(Vs) >= 3 and per_V[Vs[0]][1] == 0:
        above = [(mean[k] - mean[j]) / max(math.hypot(sem[k], sem[j]), 1e-300)
                 for j in (0, len(Vs) - 1)]
        holds = bool(0 < k < len(Vs) - 1 and min(above) > 3)
    return {"claim": f"eps_b(V) has a maximum at an intermediate rate (P = {P})",
            "criterion": "the largest mean eps_b (not fractured: counted at the end strain) "
                         "is at an interior speed, > 3 combined sem above both ends; "
                         "undecided when the slowest speed did not fracture in full",
            "measured": ", ".join(
                f"V {V:g}: {_fmt(m, e, digits=3)} ({n}"
                + (f", {per_V[V][1]} not fractured" if per_V[V][1] else "") + ")"
                for V, (m, e, n) in zip(Vs, stats)),
            "holds": holds}


def _stable_fraction_falls(members: dict) -> dict:
    """Per realisation: P at the start of the pull minus P at its fracture strain."""
    strain = np.asarray(members["strain"], float)
    P = np.asarray(members["stable_fraction"], float)
    eps_b = np.asarray(members["fracture_strain"], float)
    drops = []
    for b in range(P.shape[0]):
        i = (int(min(np.searchsorted(strain[b], eps_b[b]), P.shape[1] - 1))
             if np.isfinite(eps_b[b]) else P.shape[1] - 1)
        drops.append(P[b, 0] - P[b, i])
    mean, sem, n = statistics.mean_sem(drops)
    return {"claim": "P(eps) falls during the stretch (P = 0.8)",
            "criterion": "per realisation, P at its fracture strain (or the end) below P "
                         "at the start: mean drop > 3 sem",
            "measured": f"drop {mean:.4f} ± {sem:.2g} (sem, {n} realisations; P at the start "
                        f"{np.mean(P[:, 0]):.4f})",
            "holds": bool(np.isfinite(sem) and mean > 3 * sem)}


def _coincide_below_yield(st: dict) -> dict:
    """Stress of P = 0.8 and P = 1 below yield: equal within the spread (3 sem)."""
    a, b = st["per_P"]["0.8"], st["per_P"]["1"]
    n = min(len(a["fracture_strain"]), len(b["fracture_strain"]))
    sa, sb = np.asarray(a["stress_mean"], float), np.asarray(b["stress_mean"], float)
    m = min(len(sa), len(sb))
    # yield: the strain of the smaller of the two peak mean stresses
    i_yield = min(int(np.argmax(sa[:m])), int(np.argmax(sb[:m])))
    below = slice(1, max(2, i_yield // 2))  # the first half of the rise
    diff = np.abs(sa[below] - sb[below])
    se = np.hypot(np.asarray(a["stress_std"], float)[below],
                  np.asarray(b["stress_std"], float)[below]) / math.sqrt(n)
    worst = float(np.max(diff / np.where(se > 0, se, np.inf))) if diff.size else math.nan
    return {"claim": "below yield the P = 0.8 and P = 1 stress-strain curves coincide",
            "criterion": "|mean stress difference| < 3 sem at every record of the first half "
                         "of the rise to the lower peak",
            "measured": f"largest |difference| / sem = {worst:.2f} over {diff.size} records "
                        f"(strain up to {np.asarray(a['strain'])[below.stop - 1]:.3f})",
            "holds": bool(np.isfinite(worst) and worst < 3)}


def load_results(out: Path) -> dict:
    """Every finished ``result.json``, and the per-realisation records of the stretch."""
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
            results[f"{name}_members"] = {f"{P:g}": io.load_part(out / name, f"P{P:g}")
                                          for P in results[name]["P"]}
    return results


def _commit_of(result: dict | None) -> str | None:
    """Source commit recorded in a result (``None``: not finished, or not recorded)."""
    return ((result or {}).get("versions") or {}).get("source_commit")


def _short_commit(commit: str | None) -> str:
    if not commit:
        return "not recorded"
    return commit[:9] + ("+dirty" if commit.endswith("+dirty") else "")


def write_report(out: Path, quick: bool) -> dict:
    """``summary.json``, ``report.md`` and ``figures/`` from the finished experiments."""
    results = load_results(out)
    timings = io.read_json(out / TIMINGS) if (out / TIMINGS).exists() else {}
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    for name in results:
        for png in sorted((out / name).glob("*.png")):
            shutil.copyfile(png, figures / f"{name}_{png.name}")
    sweeps = _sweeps(results)
    if len(sweeps) > 1:
        from .scenes import plots

        plots.save(plots.rate_figure(_rate_curves(sweeps), units=sweeps[0].get("units",
                                                                               "intra")),
                   figures / "rate_sweeps.png")
    wb = pooled_weibull(results)
    if wb is not None and "parts" in wb:
        _pooled_weibull_figures(wb, figures, results[wb["parts"][0]].get("units", "intra"))
    summary = {"variant": "quick" if quick else "full", "versions": io.versions(),
               "experiments": {e.name: {"what": e.what, "finished": e.name in results,
                                        "wall_s": timings.get(e.name, {}).get("wall_s"),
                                        "source_commit": _commit_of(results.get(e.name))}
                               for e in experiments(quick)},
               "claims": claims(results), "tables": _tables(results)}
    io.write_json(out / SUMMARY, summary)
    (out / REPORT).write_text(_markdown(summary))
    print(f"[reproduce] wrote {out / REPORT}, {out / SUMMARY}, {figures}/")
    return summary


def _tables(results: dict) -> dict:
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
    sweeps = _sweeps(results)
    if sweeps:
        t["rate_sweep_units"] = sweeps[0].get("unit_labels", {}).get("speed", "d/tau")
        t["rate_sweep"] = {
            P: {f"{V:g}": {**dict(zip(("mean", "sem", "n_fractured"), statistics.mean_sem(e))),
                           "n": len(e), "end_strain": end}
                for V, e, end in _rate_points(sweeps, P)}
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
    from .scenes import plots

    per_P = {float(P): e for P, e in wb["per_P"].items()}
    plots.save(plots.weibull_figure(per_P, title=f"pooled: {' + '.join(wb['parts'])}, "
                                    f"horizon {wb['horizon_steps']} steps", units=units),
               figures / "weibull_pooled.png")
    iv = np.array([sigma_b_interval(e, e["maximum_likelihood"]) for e in per_P.values()])
    if np.isfinite(iv).all():
        plots.save(plots.sigma_b_figure(list(per_P), *iv.T, units=units),
                   figures / "sigma_b_pooled.png")


def _rate_curves(sweeps: list[dict]) -> dict[float, dict]:
    """eps_b(V) over several rate sweeps, per P, in the form of ``plots.rate_figure``."""
    curves = {}
    for P in sweeps[0]["per_P"]:
        rows = _rate_points(sweeps, P)
        ok = [np.isfinite(e) for _, e, _ in rows]
        curves[float(P)] = {
            "rate": [V for V, _, _ in rows], "end_strain": [x for _, _, x in rows],
            "fracture_strain": [e for _, e, _ in rows],
            "n_fractured": [int(f.sum()) for f in ok],
            "fracture_strain_mean": [np.mean(e[f]) if f.any() else np.nan
                                     for (_, e, _), f in zip(rows, ok)],
            "fracture_strain_std": [np.std(e[f], ddof=1) if f.sum() > 1 else np.nan
                                    for (_, e, _), f in zip(rows, ok)]}
    return curves


def _rate_cell(e: dict) -> str:
    if e["n_fractured"] == 0 and e.get("end_strain") is not None:
        return f"> {e['end_strain']:g} (0/{e['n']})"
    return f"{_fmt(e['mean'], e['sem'])} ({e['n_fractured']}/{e['n']})"


def _mean_sd(x) -> list[float]:
    x = np.asarray(x, float)
    return [float(np.mean(x)), float(np.std(x, ddof=1)) if x.size > 1 else math.nan]


def _fit(f: dict) -> dict:
    return {k: f.get(k) for k in ("sigma_b", "sigma_b_ci95", "m", "m_ci95", "note")}


def _ci(ci) -> str:
    if not ci or ci[0] is None or not np.all(np.isfinite(np.asarray(ci, float))):
        return ""
    return f"[{ci[0]:.3g}, {ci[1]:.3g}]"


def _table(title: str, header: list[str], rows: list[list], note: str = "") -> list[str]:
    """A markdown section: ``## title``, an optional note, and the table."""
    out = ["", f"## {title}", ""] + ([note, ""] if note else [])
    out += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return out + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]


def _markdown(summary: dict) -> str:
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
            [[P, *(_fmt(*e[k]) for k in ("initial_bonds", "bonds_after", "surviving_fraction",
                                         "stable_fraction", "labile_saturation")),
              f"{e['inter_row_bonds_initial'][0]:.1f} -> {e['inter_row_bonds'][0]:.1f}",
              _fmt(e["disconnected"][0], digits=2)] for P, e in t["preparation"].items()])
    for name in STRETCHES:
        if name not in t:
            continue
        i = t[f"{name}_info"]
        lines += _table(
            f"Constant-velocity stretch ({name}: V = {i['speed']:g} {i['speed_label']}"
            f"{', paired seeds' if i['paired'] else ''}, to strain {i['end_strain']:.3g})",
            ["P", "fracture strain", "fractured", "peak stress", "drag at peak"],
            [[P, _fmt(*e["fracture_strain"][:2]), f"{e['fracture_strain'][2]}/{e['n']}",
              _fmt(*e["peak_stress"][:2]), _fmt(*e["drag_at_peak"][:2])]
             for P, e in t[name].items()],
            note=f"Stress: {i['stress_normalisation']}. Fracture strain: mean over the "
                 "realisations that fractured.")
        if f"{name}_paired_difference" in t:
            d = t[f"{name}_paired_difference"]
            lines += ["", f"Paired difference eps_b(0.8) - eps_b(1): {_fmt(d['mean'], d['sem'])}"
                      f" ({d['n_pairs']} pairs, z = {d['z']:.2f}; P = 0.8 members not "
                      f"fractured by the end, counted there: {d['n_censored_a']})."]
    if "weibull" in t:
        i = t["weibull_info"]
        rows = []
        for P, e in t["weibull"].items():
            ml, ls = e["maximum_likelihood"], e["least_squares"]
            n = sorted(set(np.atleast_1d(e["n"]).tolist()))
            rows.append([P, "/".join(str(k) for k in n),
                         ", ".join(f"{s:g}: {p:.2f}" for s, p in zip(e["sigma"], e["p_break"])),
                         f"{_fmt(ml['sigma_b'])} {_ci(ml['sigma_b_ci95'])}",
                         f"{_fmt(ml['m'], digits=3)} {_ci(ml['m_ci95'])}",
                         _fmt(ls["sigma_b"]), _fmt(ls["m"], digits=3)])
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
                        [[n, e.get("scene", ""), *(_fmt(e.get(k)) for k in (
                            "final_strain", "strain_relaxed", "relaxed_fraction",
                            "tau_fit_over_tau_R"))] for n, e in t["glsm"].items()])
    if "calibration" in t:
        lines += _table("Calibration of kT: preparation of the 8x10 sample (8 seeds, P = 0.8; "
                        "mean ± sd)",
                        ["kT", "surviving fraction", "s", "inter-row bonds before -> after",
                         "disconnected"],
                        [[kT, _fmt(*e["surviving_fraction"]), _fmt(*e["labile_saturation"]),
                          f"{e['inter_row_bonds_initial'][0]:.1f} -> "
                          f"{e['inter_row_bonds'][0]:.1f}", _fmt(e["disconnected"][0], digits=2)]
                         for kT, e in t["calibration"].items()])
    if "sensitivity" in t:
        lines += _table("Sensitivity to the open points: 5x10 stretch at the default speed, "
                        "4 paired seeds",
                        ["variant", "eps_b P = 0.8", "eps_b P = 1", "paired difference",
                         "peak stress 0.8 / 1"],
                        [[n, f"{_fmt(*e['0.8'][:2])} ({e['0.8'][2]})",
                          f"{_fmt(*e['1'][:2])} ({e['1'][2]})",
                          _fmt(e["paired_difference"]["mean"], e["paired_difference"]["sem"]),
                          f"{_fmt(e['0.8'][3], digits=3)} / {_fmt(e['1'][3], digits=3)}"]
                         for n, e in t["sensitivity"].items()])
    if summary["claims"]:
        lines += _table("Qualitative claims of docs/model.md s.4",
                        ["claim", "criterion", "measured", "holds"],
                        [[c["claim"], c["criterion"], c["measured"],
                          HOLDS[c["holds"]]]
                         for c in summary["claims"]])
    return "\n".join(lines) + "\n"


# --- command line ------------------------------------------------------------------------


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
    from .scenes.cli import _common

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

    p = sub.add_parser("preparation", formatter_class=Formatter,
                       help=command_help("preparation"))
    _common(p, sweep=("P",), seeds=8, start_from=False)
    p.set_defaults(func=preparation_stats)
