r"""The qualitative claims of docs/model.md s.4, as pure functions of loaded results.

``results``: experiment name -> its ``result.json`` (the names of
:mod:`nanogel_jax.experiments.publication`), and ``"<stretch>_members"``: P -> the
per-realisation stretch records. Each claim is a dict: ``claim``, ``criterion``,
``measured`` (text) and ``holds`` (True / False / None when the data cannot decide).

* the dual-crosslinked sample fractures later: the paired difference
  :math:`\bar d = \overline{\varepsilon_b(0.8) - \varepsilon_b(1)}` over shared seeds
  (an unfractured P = 0.8 member counted at its end strain, a lower bound) above
  :math:`3\,\mathrm{se}(\bar d)` (:func:`paired_difference`);
* :math:`P(\varepsilon)` falls during the stretch: the mean per-realisation drop from the
  start to the fracture strain above 3 standard errors;
* below yield the stress-strain curves coincide: :math:`|\bar\sigma_{0.8} -
  \bar\sigma_1| < 3\sqrt{s_{0.8}^2 + s_1^2}/\sqrt n` over the first half of the rise;
* :math:`\varepsilon_b(V)` and :math:`\sigma_b(P)` peak inside the range: the largest
  value at an interior point, clearly above both ends (:func:`pooled_weibull`,
  :func:`sigma_b_interval` for the constant-stress fits).
"""

from __future__ import annotations

import math

import numpy as np

from . import statistics

STRETCHES = ("stretch",)  # the paired stretch experiments
RATE_SWEEPS = ("rate_sweep", "rate_sweep_slow")
WEIBULLS = ("weibull", "weibull_fine")  # constant-stress parts, pooled per P


def fmt(m, e=None, digits=4) -> str:
    """``m`` (or ``m ± e``) to ``digits`` significant digits, ``n/a`` where undefined."""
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
    d = statistics.paired(np.where(censored_a, end, ea)[ok], eb[ok])
    return {"mean": d["mean"], "sem": d["sem"], "n_pairs": d["n"],
            "n_left_out": int((~ok).sum()), "n_censored_a": int((censored_a & ok).sum()),
            "end_strain": end, "z": d["z"]}


def claims(results: dict) -> list[dict]:
    """The qualitative claims of docs/model.md s.4 the data can check, each with its numbers.

    ``results``: experiment name -> its ``result.json``; ``"stretch_members"``: P -> the
    per-realisation stretch records (the run folder's parts).

    Every entry: ``claim``, ``measured`` (text), ``holds`` (True / False / None when the
    data cannot decide) and ``criterion``.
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
            "measured": f"{fmt(d['mean'])} ± {fmt(d['sem'], digits=2)} (sem, "
                        f"{d['n_pairs']} pairs; not fractured by the end: "
                        f"{d['n_censored_a']} at P = 0.8, counted at the end strain, "
                        f"{d['n_left_out']} at P = 1, left out)",
            "holds": bool(np.isfinite(d["z"]) and d["z"] > 3 and d["n_left_out"] == 0)})
        members = results.get(f"{name}_members", {}).get("0.8")
        found = [_stable_fraction_falls(members)] if members is not None else []
        for c in [*found, _coincide_below_yield(st)]:
            out.append(c | {"claim": c["claim"] + at, "experiment": name})
    sweeps = rate_sweeps(results)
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
    from . import weibull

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
            for sigma, k in zip(e["sigma"], e["n_broken"], strict=True):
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
            "measured": ", ".join(f"P {P}: {fmt(e)} [{fmt(lo, digits=3)}, "
                                  f"{fmt(hi, digits=3)}]"
                                  for P, (e, lo, hi) in zip(Ps, iv, strict=True)),
            "holds": holds}


def rate_sweeps(results: dict) -> list[dict]:
    """The finished rate sweeps (fast and slow part)."""
    return [results[n] for n in RATE_SWEEPS if n in results]


def rate_points(sweeps: list[dict], P: str) -> list[tuple[float, np.ndarray, float]]:
    """``(V, fracture strains, end strain)`` of one P over every sweep, by speed."""
    return sorted(((float(V), np.asarray(e, float), rs["end_strain"]) for rs in sweeps
                   for V, e in zip(rs["rate"], rs["per_P"][P]["fracture_strain"], strict=True)),
                  key=lambda row: row[0])


def _rate_maximum(sweeps: list[dict], P: str) -> dict:
    """Does eps_b(V) of one P peak at an interior speed, clearly above both ends?

    ``sweeps``: rate-sweep results, each with ``"end_strain"`` (its ``--max-strain``). A
    realisation not fractured by the end counts there, a lower bound; the slowest speed
    must then have fractured in full, or its eps_b is only bounded from below.
    """
    per_V = {V: (np.where(np.isfinite(e), e, end), int((~np.isfinite(e)).sum()))
             for V, e, end in rate_points(sweeps, P)}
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
                f"V {V:g}: {fmt(m, e, digits=3)} ({n}"
                + (f", {per_V[V][1]} not fractured" if per_V[V][1] else "") + ")"
                for V, (m, e, n) in zip(Vs, stats, strict=True)),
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
