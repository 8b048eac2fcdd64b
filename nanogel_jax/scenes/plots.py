r"""Plots of the scenes: stress-strain with :math:`P(\varepsilon)` and :math:`s(\varepsilon)`,
the Weibull probability plot with its fits, :math:`\sigma_b(P)`, :math:`\varepsilon_b(V)`, and
network snapshots before, during and after fracture.

Every stress axis states the normalisation: right-edge network force / :math:`H_0`, in
units of :math:`\kappa` or, with ``units="bond"``, of :math:`\kappa_{bond}`; speeds are in
:math:`d/\tau` or :math:`d/\tau_{bond}` (:mod:`nanogel_jax.units`).
"""

from __future__ import annotations

import numpy as np

from ..analysis.weibull import weibull_cdf
from ..plotting import _agg, draw_sample, save
from ..units import labels


def stretch_figure(summaries: dict[float, dict], title: str | None = None,
                   units: str = "intra"):
    """Three panels over strain: mean stress (band: one std; dashed: drag), P, s.

    ``summaries`` maps P to :func:`nanogel_jax.scenes.stretch.summarise` output, its
    stresses in the reading ``units``.
    """
    plt = _agg()
    fig, axes = plt.subplots(3, 1, figsize=(7, 8.5), sharex=True,
                             gridspec_kw={"height_ratios": [2.2, 1, 1]})
    for k, (P, s) in enumerate(sorted(summaries.items())):
        c = f"C{k}"
        eps = s["strain"]
        m, sd = s["stress_mean"], s["stress_std"]
        eb, sem = s["fracture_strain_mean"], s["fracture_strain_sem"]
        lab = f"P = {P:g}: $\\varepsilon_b$ = " + (
            "none" if not np.isfinite(eb) else f"{eb:.3f}" if not np.isfinite(sem)
            else f"{eb:.3f} $\\pm$ {sem:.3f} (sem)")
        lab += f", {s['n_fractured']}/{len(s['fracture_strain'])} fractured"
        axes[0].plot(eps, m, color=c, label=lab)
        axes[0].fill_between(eps, m - sd, m + sd, color=c, alpha=0.2, lw=0)
        axes[0].plot(eps, s["drag_stress_mean"], color=c, ls="--", lw=0.8)
        for e in s["fracture_strain"]:
            if np.isfinite(e):
                axes[0].axvline(e, color=c, lw=0.5, alpha=0.5)
        axes[1].plot(eps, s["P_of_strain"], color=c)
        axes[2].plot(eps, s["saturation_of_strain"], color=c)
    axes[0].axhline(0, color="0.5", lw=0.5)
    kappa = labels(units, tex=True)["stress"]
    axes[0].set_ylabel(f"$\\sigma$ = right-edge force / $H_0$  [{kappa}]")
    axes[0].legend(fontsize=7, title="line: mean; band: $\\pm$ 1 std over realisations; "
                   "dashed: mean viscous drag\nticks: each $\\varepsilon_b$; $\\varepsilon_b$: "
                   "mean $\\pm$ standard error (sem) over the fractured", title_fontsize=7)
    axes[1].set_ylabel(r"$P(\varepsilon) = N_s/N_{tot}$")
    axes[2].set_ylabel(r"$s = N_l / N_l^{max}$")
    axes[2].set_xlabel(r"strain $\varepsilon = (L - L_0)/L_0$")
    if title:
        axes[0].set_title(title, fontsize=9)
    return fig


def _transition_window(fits: dict[float, dict]) -> tuple[float, float]:
    """Stresses from the last one at which no P broke anything below its first break, to
    the first one at which every P broke everything above its last survivor."""
    lo, hi = [], []
    for f in fits.values():
        sigma, p = np.asarray(f["sigma"], float), np.asarray(f["p_break"], float)
        if np.all(p == 0) or np.all(p == 1):  # no transition: show all its stresses
            lo.append(sigma.min())
            hi.append(sigma.max())
            continue
        some, not_all = sigma[p > 0], sigma[p < 1]
        first, last = (some.min() if some.size else sigma.max(),
                       not_all.max() if not_all.size else sigma.min())
        lo.append(sigma[sigma < first].max() if (sigma < first).any() else sigma.min())
        hi.append(sigma[sigma > last].min() if (sigma > last).any() else sigma.max())
    lo_s, hi_s = min(lo), max(hi)
    pad = min(0.03 * (hi_s - lo_s), 0.5 * lo_s) if hi_s > lo_s else 0.05 * lo_s
    return lo_s - pad, hi_s + pad


def _fitted(fit: dict) -> bool:
    """A fit that identified sigma_b (``None``: NaN read back from JSON)."""
    value = fit.get("sigma_b")
    return value is not None and bool(np.isfinite(value))


def _no_fit(p) -> str:
    """Why p_b(sigma) identifies no Weibull law."""
    p = np.asarray(p, float)
    if np.all(p == 0):
        return "no fit: none broke"
    if np.all(p == 1):
        return "no fit: all broke"
    if not np.any((p > 0) & (p < 1)):
        return "no fit: a step from none to all broke"
    return "no fit"


def weibull_figure(fits: dict[float, dict], title: str | None = None, units: str = "intra"):
    r"""p_b(sigma) with the fitted Weibull law, and the Weibull probability plot.

    Left: the fraction broken within the horizon at each stress (bars: binomial standard
    error) and the maximum-likelihood law :math:`p_b = 1 - \exp[-(\sigma/\sigma_b)^m]`.
    Right: :math:`\ln(-\ln(1-p_b))` against :math:`\ln\sigma` for the stresses with
    0 < p_b < 1, with both fits (solid: maximum likelihood, dotted: least squares). Both
    panels show the transition window: from the last stress at which no P broke anything
    to the first at which every P broke everything, and every stress of a P for which
    nothing or everything broke. A P without a fit is annotated in both panels
    ("no fit: none broke" / "no fit: all broke").

    ``fits`` maps P to a dict with ``sigma``, ``p_break``, ``n`` (per stress or one for
    all) and the ``least_squares`` / ``maximum_likelihood`` results of
    :mod:`nanogel_jax.analysis.weibull`, stresses in the reading ``units``.
    """
    plt = _agg()
    fig, (ax_p, ax_w) = plt.subplots(1, 2, figsize=(11, 5.2))
    lo, hi = _transition_window(fits)
    x = np.linspace(lo, hi, 200)
    unfitted = []
    for k, (P, f) in enumerate(sorted(fits.items())):
        c = f"C{k}"
        sigma, p = np.asarray(f["sigma"], float), np.asarray(f["p_break"], float)
        n = np.broadcast_to(np.asarray(f.get("n", 1), float), p.shape)
        shown = (sigma >= lo) & (sigma <= hi)
        ml, ls = f.get("maximum_likelihood") or {}, f.get("least_squares") or {}
        label = f"P = {P:g}"
        if _fitted(ml):
            label += f": ML $\\sigma_b$ = {ml['sigma_b']:.4g}, m = {ml['m']:.3g}"
            ax_p.plot(x, weibull_cdf(x, ml["sigma_b"], ml["m"]), "-", color=c, lw=1)
        if _fitted(ls):
            label += f"; LS {ls['sigma_b']:.4g}, {ls['m']:.3g}"
        if not (_fitted(ml) or _fitted(ls)):
            label += f": {_no_fit(p)}"
            unfitted.append((c, label))
        ax_p.errorbar(sigma[shown], p[shown], yerr=np.sqrt(p * (1 - p) / n)[shown], fmt="o",
                      ms=4, capsize=2, color=c, label=label)
        inner = shown & (p > 0) & (p < 1)
        ax_w.plot(np.log(sigma[inner]), np.log(-np.log1p(-p[inner])), "o", color=c)
        for fit, style in ((ml, "-"), (ls, ":")):
            if _fitted(fit):
                ax_w.plot(np.log(x), fit["m"] * (np.log(x) - np.log(fit["sigma_b"])), style,
                          color=c, lw=1)
    ax_p.set_xlim(lo, hi)
    kappa = labels(units, tex=True)["stress"]
    ax_p.set_xlabel(f"$\\sigma$ = applied edge force / $H_0$ [{kappa}]")
    ax_p.set_ylabel(r"$p_b$ (broken within the horizon)")
    ax_p.set_ylim(-0.05, 1.05)
    ax_p.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15),  # clear of points
                title="points: fraction broken, bars: binomial standard error; lines: ML fit",
                title_fontsize=7)
    ax_w.set_xlim(np.log(lo), np.log(hi))
    ax_w.set_ylim(np.log(-np.log1p(-0.02)), np.log(-np.log(0.02)))
    ax_w.set_xlabel(r"$\ln \sigma$")
    ax_w.set_ylabel(r"$\ln[-\ln(1 - p_b)]$  (0.02 < $p_b$ < 0.98 shown)")
    ax_w.text(0.02, 0.98, "points: 0 < $p_b$ < 1; solid: ML fit, dotted: least squares",
              transform=ax_w.transAxes, fontsize=7, va="top")
    for row, (c, label) in enumerate(unfitted, start=1):
        ax_w.text(0.02, 0.98 - 0.06 * row, label, transform=ax_w.transAxes, fontsize=7,
                  va="top", color=c)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def sigma_b_figure(P, sigma_b, lo, hi, units: str = "intra"):
    r""":math:`\sigma_b(P)` with its 95% intervals (maximum likelihood), in the reading
    ``units``."""
    plt = _agg()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    P, sb = np.asarray(P, float), np.asarray(sigma_b, float)
    err = np.abs(np.stack([sb - np.asarray(lo, float), np.asarray(hi, float) - sb]))
    ax.errorbar(P, sb, yerr=err, fmt="o-", capsize=3)
    ax.set_xlabel("P = N_stable / N_total")
    kappa = labels(units, tex=True)["stress"]
    ax.set_ylabel(f"$\\sigma_b$ (edge force / $H_0$) [{kappa}]")
    return fig


def rate_figure(curves: dict[float, dict], end_strain: float | None = None,
                units: str = "intra"):
    r""":math:`\varepsilon_b(V)` for each P, log x axis (V in the reading ``units``).

    Per speed: the mean over the realisations that fractured (bars: standard error), each
    of them (small dots, where ``"fracture_strain"`` lists them) and, where some did not
    fracture by the end of the pull, an open triangle at the end strain (a lower bound)
    labelled with their count.

    ``curves`` maps P to ``rate``, ``n_fractured``, ``fracture_strain_mean`` and
    ``fracture_strain_std`` per speed, optionally ``fracture_strain`` (the realisations,
    NaN or ``None``: not fractured) or ``n`` (realisations), and ``end_strain`` (per
    speed; ``end_strain`` gives one for every speed instead).
    """
    plt = _agg()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for k, (P, c) in enumerate(sorted(curves.items())):
        color = f"C{k}"
        rate = np.asarray(c["rate"], float)
        fractured = np.asarray(c["n_fractured"])
        ax.errorbar(rate, c["fracture_strain_mean"],
                    yerr=np.asarray(c["fracture_strain_std"], float)
                    / np.sqrt(np.maximum(fractured, 1)),
                    fmt="o-", capsize=3, color=color, label=f"P = {P:g}")
        if "fracture_strain" in c:
            members = [np.asarray(r, float) for r in c["fracture_strain"]]
            n = np.array([len(r) for r in members])
            for V, r in zip(rate, members):
                ax.plot(np.full(np.isfinite(r).sum(), V), r[np.isfinite(r)], ".", ms=4,
                        alpha=0.5, color=color)
        else:
            n = np.asarray(c.get("n", fractured))
        ends = np.asarray(c.get("end_strain", [end_strain] * len(rate)), float)
        censored = (fractured < n) & np.isfinite(ends)
        if censored.any():
            # side by side where several P have unfractured members at one speed
            shift = 10 ** (0.04 * (k - (len(curves) - 1) / 2))
            ax.plot(rate[censored] * shift, ends[censored], "^", mfc="none", ms=9, color=color,
                    label=f"P = {P:g}: not fractured by the end (count)")
            for V, e, m in zip(rate[censored] * shift, ends[censored],
                               (n - fractured)[censored]):
                ax.annotate(str(m), (V, e), textcoords="offset points", xytext=(6, -3),
                            fontsize=7, color=color)
    ax.set_xscale("log")
    ax.set_xlabel(f"pulling speed V [{labels(units, tex=True)['speed']}]")
    ax.set_ylabel(r"fracture strain $\varepsilon_b$")
    dots = any("fracture_strain" in c for c in curves.values())
    ax.legend(fontsize=8, title="mean $\\pm$ standard error (sem) over the fractured"
              + ("; dots: each realisation" if dots else ""), title_fontsize=7)
    return fig


def snapshots_figure(model, states, labels):
    """Network snapshots side by side (e.g. before, during and after fracture)."""
    plt = _agg()
    t = model.topology
    fig, axes = plt.subplots(len(states), 1, figsize=(7, 3.2 * len(states) * t.rows / t.cols
                                                      + 1.0))
    axes = np.atleast_1d(axes)
    for ax, st, lab in zip(axes, states, labels, strict=True):
        draw_sample(model, st, ax=ax, title=lab, show_broken=False)
    return fig


__all__ = ["rate_figure", "save", "sigma_b_figure", "snapshots_figure", "stretch_figure",
           "weibull_figure"]
