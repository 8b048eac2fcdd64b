r"""The Weibull probability plot of :math:`p_b(\sigma)` with its fits; :math:`\sigma_b(P)`."""

from __future__ import annotations

import numpy as np

from ..analysis.weibull import weibull_cdf
from ..units import labels
from .figures import _agg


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
