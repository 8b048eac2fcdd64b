r"""The fast setting against the default on paired pulls: the settings compared, the
criteria and their verdicts, and the validation table of ``nanogel readings report``.

Criteria: the 95% interval of the relative difference of the mean fracture strain
(paired by seed, at the common end strain) inside +-:data:`TOLERANCE`, and the mean
stress below the yield strain within :data:`STRESS_TOLERANCE` of the peak stress
(:func:`validation_table`; :func:`stress_verdict` tests the largest difference at any
record, and the table gives beside it the paired offset of the whole curve below yield,
:func:`stress_bias`). The pulls are those of the ``validation`` plan of
:mod:`nanogel_jax.experiments.readings`, one folder per setting, speed and seed block.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import io
from ..analysis import statistics
from ..presets import PRESETS

# the presets (Euler at 0.02 and 0.04, with the draws of the default's two and four
# steps) and Euler at 0.04 drawing its own numbers (the fast setting of the earlier pulls)
FAST = dict(PRESETS["fast"])
FASTER = dict(PRESETS["faster"])
FASTER_OWN_DRAWS = {"integrator": "euler", "dt": 0.04}
DEFAULT = {"integrator": "rk4", "dt": 0.01}
# the settings of the table, in its order
TABLE_SETTINGS = (FAST, FASTER, FASTER_OWN_DRAWS)
VALIDATION_SPEEDS = (3e-4, 1.67e-4, 1e-4)
# the default's pull at the slower speeds stops past the all-stable fracture (cost)
DEFAULT_END_STRAIN = {1.67e-4: 0.25, 1e-4: 0.2, 5e-5: 0.2, 1.67e-5: 0.2}
# further seed blocks of the validation, pooled with the plan's eight where finished,
# and the blocks run at each of the validation speeds
EXTRA_SEEDS = tuple(tuple(range(a, a + 8)) for a in range(8, 88, 8))
SPEED_EXTRA_SEEDS = {3e-4: EXTRA_SEEDS[:5], 1.67e-4: EXTRA_SEEDS[:3], 1e-4: EXTRA_SEEDS[:2]}
# faster pulls of 8x10 (d/tau): the rate sweep's fastest (1e-2 d/tau_bond) and the
# stretch's 1e-3 d/tau; the fast preset only, over the plan's seeds and more blocks
SWEEP_SPEEDS = (1.67e-3, 1e-3)
SWEEP_EXTRA_SEEDS = {1.67e-3: EXTRA_SEEDS[:1], 1e-3: EXTRA_SEEDS}
# 12x15 at the speed of the headline ``bond`` pulls (1e-3 d/tau_bond): the preset ``fast``
# against the default, both to the default's end strain there
LARGE_SPEEDS = (1.67e-4,)
# the rate sweep's slower end on 8x10 (3e-4 and 1e-4 d/tau_bond): the preset ``fast``
# against the default, both to the default's end strain there
SLOW_SWEEP_SPEEDS = (5e-5, 1.67e-5)
SLOW_SWEEP_EXTRA_SEEDS = {5e-5: (), 1.67e-5: EXTRA_SEEDS[:3]}
# (sample, speed in d/tau) of the table, in its order
CHECKS = (*(("8x10", v) for v in (*SWEEP_SPEEDS, *VALIDATION_SPEEDS, *SLOW_SWEEP_SPEEDS)),
          *(("12x15", v) for v in LARGE_SPEEDS))


def _seeds_suffix(seeds) -> str:
    return f"_seeds{seeds[0]}-{seeds[-1]}"


def _tag(setting):
    k = setting.get("draw_substeps", 1)
    return f"{setting['integrator']}{setting['dt']:g}" + (f"k{k}" if k > 1 else "")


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
NEAR_STRAIN = 0.025  # a seed "near" the default's: fracture strains this close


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


def stress_bias(fast, ref, below) -> tuple[float, float]:
    r"""The mean stress difference below yield, fast minus default, over the peak: per
    seed the mean over the records ``below`` of :math:`(s_{fast} - s_{default})/\hat s`
    (:math:`\hat s` the default's peak mean stress), then the mean over the seeds and its
    standard error (paired). Where :func:`stress_verdict` tests the largest difference
    of any record, this tests a systematic offset of the whole curve below yield, with
    the power of every record. Returns ``(mean, standard error)``."""
    peak = float(np.max(np.asarray(ref, float).mean(axis=0)))
    d = (np.asarray(fast, float)[:, below] - np.asarray(ref, float)[:, below]) / peak
    if d.size == 0:
        return float("nan"), float("nan")
    per_seed = d.mean(axis=1)
    n = per_seed.size
    sem = float(per_seed.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return float(per_seed.mean()), sem


def _blocks(folder: Path, v: float, settings, sample: str = "8x10"
            ) -> list[list[tuple[dict, dict]]]:
    """The seed blocks of ``sample`` at speed ``v`` finished under every one of
    ``settings``: per block ``[(result, records) per setting]``, the plan's seeds first,
    then the extra ones (:data:`EXTRA_SEEDS`)."""
    out = []
    for suffix in ("", *(_seeds_suffix(s) for s in EXTRA_SEEDS)):
        paths = [folder / f"{sample}_V{v:g}_{_tag(s)}{suffix}" for s in settings]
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
    """One row per fast setting (:data:`TABLE_SETTINGS`), sample and speed
    (:data:`CHECKS`) and P: the fast setting against the default, where both have
    finished a block.

    Fracture strains are censored at the earliest end of a pull in which a member
    outlasted it (a member unfractured by then counts at it; :func:`_censoring`), so a
    default pull stopped early (cost) still checks the fast one up to its end, and a
    block whose members all fractured censors nothing. The seeds of every block
    finished under both settings are pooled (the plan's eight, then those of
    :data:`EXTRA_SEEDS`). Under its own draws the fast pull fires its kinetic events
    with other random numbers than the default, and even with the default's draws (the
    preset) two trajectories part once an event falls differently, so where bonds break
    before yield or realisations heal the comparison is statistical: each verdict says
    ``unresolved`` when the seeds cannot decide it (:func:`fracture_verdict`,
    :func:`stress_verdict`).
    Each row also gives the claim-3 statistic (paired difference P = 0.8 minus P = 1)
    under both settings.
    """
    from ..scenes.stretch import summarise

    rows = []
    for setting, (sample, v) in ((s, c) for s in TABLE_SETTINGS for c in CHECKS):
        blocks = _blocks(folder, v, (setting, DEFAULT), sample)
        if not blocks:
            continue
        rf = blocks[0][0][0]
        Ps = rf["experiment"]["P"]
        claim_end = min(_censoring(*r, k, P) for b in blocks for r in b
                        for k, P in enumerate(Ps))
        claim = [_paired_at_pooled(blocks, i, claim_end) for i in (0, 1)]
        for k, P in enumerate(Ps):
            end = min(_censoring(*r, k, P) for b in blocks for r in b)
            (eps_f, ra), (eps_r, rb) = (_pooled(blocks, i, P, k, end) for i in (0, 1))
            rel, ci, n = _relative_difference(eps_f, eps_r)
            y = float(np.nanmin(np.concatenate(
                [b[1][0]["per_P"][f"{P:g}"]["yield_strain"] for b in blocks]).astype(float)))
            # the strain of each record over the members still pulled there
            below = summarise(ra)["strain"] < y
            s_verdict, stress_err, stress_z = stress_verdict(ra["stress"], rb["stress"], below)
            bias = stress_bias(ra["stress"], rb["stress"], below)
            f_verdict = fracture_verdict(ci)
            apart = np.abs(eps_f - eps_r)
            rows.append({"setting": _label(setting), "sample": sample, "V": v, "P": P,
                         "draws": _draws(setting), "n_paired": n,
                         # less than half a record apart: the same record strain
                         "same_record": int(np.sum(
                             apart < 0.5 * rf["experiment"]["record_strain"])),
                         "near": int(np.sum(apart <= NEAR_STRAIN)),
                         "compared_to_strain": _finite_or_none(end),
                         "eps_b_fast": float(eps_f.mean()), "eps_b_default": float(eps_r.mean()),
                         # per seed, censored at compared_to_strain
                         "eps_b_pairs": [eps_f.tolist(), eps_r.tolist()],
                         "relative_difference": rel, "ci95": ci, "fracture_strain": f_verdict,
                         "stress_error_below_yield": stress_err, "stress_error_z": stress_z,
                         "stress_below_yield": s_verdict,
                         "stress_bias_below_yield": bias,
                         "passes": bool(f_verdict == s_verdict == "passes"),
                         "claim_3_to_strain": _finite_or_none(claim_end),
                         "claim_3_fast": claim[0],
                         "claim_3_default": claim[1],
                         "wall_s": [sum(b[i][0]["wall_s"] for b in blocks) for i in (0, 1)]})
    return rows


def _label(setting: dict) -> str:
    """``faster: euler 0.04 shared``: the preset (where the setting is one), integrator,
    step and draws of a fast setting."""
    preset = [f"{n}: " for n, p in PRESETS.items() if p == setting]
    return "".join(preset) + f"{setting['integrator']} {setting['dt']:g} {_draws(setting)}"


def _draws(setting: dict) -> str:
    """``shared`` where the fast pull fires its events with the default's random
    numbers (``draw_substeps``), ``own`` where it draws its own."""
    return "shared" if setting.get("draw_substeps", 1) > 1 else "own"


def _censoring(result: dict, records: dict, k: int, P: float) -> float:
    """The strain at which a pull censors the fracture strains of ``P`` (its ``k``-th
    P): the end of its records where a member of ``P`` outlasted the pull, ``inf`` where
    every one fractured (the pull then stops at the last fracture, and nothing is
    censored)."""
    eps = np.asarray(result["per_P"][f"{P:g}"]["fracture_strain"], float)
    if np.all(np.isfinite(eps)):
        return np.inf
    return float(_of_P(result, records, k)["strain"][:, -1].max())


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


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
    rows = ["| fast setting (draws) | sample | V (d/tau) | P | paired seeds | eps_b fast / default "
            "(to strain) | seeds at the default's record / within 0.025 | relative "
            "difference, 95% interval | fracture strain | stress "
            "below yield: largest difference / peak (standard errors) | stress | mean "
            "difference below yield / peak, paired | claim 3 fast / default (to strain) | "
            "wall fast / default |",
            "|---" * 14 + "|"]
    for r in validation_table(folder):
        rows.append(
            f"| {r['setting']} | {r['sample']} | {r['V']:g} | {r['P']:g} | {r['n_paired']} | "
            f"{r['eps_b_fast']:.3f} / "
            f"{r['eps_b_default']:.3f} "
            f"({_to_strain(r['compared_to_strain'])}) | "
            f"{r['same_record']} / {r['near']} | "
            f"{100 * r['relative_difference']:+.1f}% "
            f"[{100 * r['ci95'][0]:+.1f}%, {100 * r['ci95'][1]:+.1f}%] | "
            f"{r['fracture_strain']} | {100 * r['stress_error_below_yield']:.1f}% "
            f"({r['stress_error_z']:.1f}) | {r['stress_below_yield']} | "
            f"{100 * r['stress_bias_below_yield'][0]:+.2f}% +- "
            f"{100 * r['stress_bias_below_yield'][1]:.2f}% | "
            f"{r['claim_3_fast'][0]:+.3f} +- {r['claim_3_fast'][1]:.3f} / "
            f"{r['claim_3_default'][0]:+.3f} +- {r['claim_3_default'][1]:.3f} "
            f"({_to_strain(r['claim_3_to_strain'])}) | "
            f"{r['wall_s'][0] / 60:.0f} / {r['wall_s'][1] / 60:.0f} min |")
    return "\n".join(rows)


def validation_figures(folder: Path, figures: Path) -> list[Path]:
    """One PNG per fast setting of :func:`validation_table` in ``figures``,
    ``validation_<integrator><dt>[k<draw substeps>].png``: its paired fracture strains
    against the default's at every speed (:func:`nanogel_jax.plotting.validation_figure`).
    Returns the paths written."""
    from ..plotting import save, validation_figure

    rows = validation_table(folder)
    written = []
    for setting in TABLE_SETTINGS:
        if any(r["setting"] == _label(setting) for r in rows):
            png = Path(figures) / f"validation_{_tag(setting)}.png"
            save(validation_figure(rows, _label(setting), near=NEAR_STRAIN), png)
            written.append(png)
    return written


def _to_strain(end: float | None) -> str:
    """The strain a comparison is censored at, or ``fracture`` where none outlasted."""
    return "fracture" if end is None else f"{end:.2f}"
