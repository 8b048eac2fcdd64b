r"""Plots of the scenes: stress-strain with :math:`P(\varepsilon)` and :math:`s(\varepsilon)`,
the Weibull probability plot with its fits, :math:`\sigma_b(P)`, :math:`\varepsilon_b(V)`, and
network snapshots before, during and after fracture.

Every stress axis states the normalisation: right-edge network force / :math:`H_0`, in
units of :math:`\kappa`.
"""

from __future__ import annotations

import numpy as np

from ..plotting import _agg, draw_sample, save

STRESS_LABEL = r"$\sigma$ = right-edge force / $H_0$  [$\kappa$]"


def stretch_figure(summaries: dict[float, dict], title: str | None = None):
    """Three panels over strain: mean stress (band: one std; dashed: drag), P, s.

    ``summaries`` maps P to :func:`nanogel_jax.scenes.stretch.summarise` output.
    """
    plt = _agg()
    fig, axes = plt.subplots(3, 1, figsize=(7, 8.5), sharex=True,
                             gridspec_kw={"height_ratios": [2.2, 1, 1]})
    for k, (P, s) in enumerate(sorted(summaries.items())):
        c = f"C{k}"
        eps = s["strain"]
        m, sd = s["stress_mean"], s["stress_std"]
        lab = (f"P = {P:g}: $\\varepsilon_b$ = {s['fracture_strain_mean']:.3f} "
               f"$\\pm$ {s['fracture_strain_sem']:.3f} ({s['n_fractured']}/"
               f"{len(s['fracture_strain'])} fractured)")
        axes[0].plot(eps, m, color=c, label=lab)
        axes[0].fill_between(eps, m - sd, m + sd, color=c, alpha=0.2, lw=0)
        axes[0].plot(eps, s["drag_stress_mean"], color=c, ls="--", lw=0.8)
        for e in s["fracture_strain"]:
            if np.isfinite(e):
                axes[0].axvline(e, color=c, lw=0.5, alpha=0.5)
        axes[1].plot(eps, s["P_of_strain"], color=c)
        axes[2].plot(eps, s["saturation_of_strain"], color=c)
    axes[0].axhline(0, color="0.5", lw=0.5)
    axes[0].set_ylabel(STRESS_LABEL)
    axes[0].legend(fontsize=7, title="mean $\\pm$ std; dashed: viscous drag; "
                   "ticks: $\\varepsilon_b$", title_fontsize=7)
    axes[1].set_ylabel(r"$P(\varepsilon) = N_s/N_{tot}$")
    axes[2].set_ylabel(r"$s = N_l / N_l^{max}$")
    axes[2].set_xlabel(r"strain $\varepsilon = (L - L_0)/L_0$")
    if title:
        axes[0].set_title(title, fontsize=9)
    return fig


def weibull_figure(fits: dict[float, dict], title: str | None = None):
    r"""Weibull probability plot :math:`\ln(-\ln(1-p_b))` vs :math:`\ln\sigma` with both fits.

    ``fits`` maps P to a dict with ``sigma``, ``p_break``, ``n`` and the
    ``least_squares`` / ``maximum_likelihood`` results of
    :mod:`nanogel_jax.analysis.weibull`. Points with p = 0 or 1 are drawn at the edges.
    """
    plt = _agg()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, (P, f) in enumerate(sorted(fits.items())):
        c = f"C{k}"
        sigma, p = np.asarray(f["sigma"], float), np.asarray(f["p_break"], float)
        inner = (p > 0) & (p < 1)
        ax.plot(np.log(sigma[inner]), np.log(-np.log1p(-p[inner])), "o", color=c,
                label=f"P = {P:g}")
        lo, hi = np.log(sigma.min()), np.log(sigma.max())
        x = np.linspace(lo - 0.1, hi + 0.1, 50)
        for name, ls in (("maximum_likelihood", "-"), ("least_squares", ":")):
            fit = f.get(name)
            if fit and np.isfinite(fit.get("sigma_b", np.nan)):
                ax.plot(x, fit["m"] * (x - np.log(fit["sigma_b"])), ls, color=c,
                        label=f"  {name.replace('_', ' ')}: $\\sigma_b$ = {fit['sigma_b']:.4g}, "
                        f"m = {fit['m']:.3g}")
    ax.set_xlabel(r"$\ln \sigma$  ($\sigma$ = applied edge force / $H_0$ [$\kappa$])")
    ax.set_ylabel(r"$\ln[-\ln(1 - p_b)]$")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def sigma_b_figure(P, sigma_b, lo, hi):
    r""":math:`\sigma_b(P)` with its 95% intervals (maximum likelihood)."""
    plt = _agg()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    P, sb = np.asarray(P, float), np.asarray(sigma_b, float)
    err = np.abs(np.stack([sb - np.asarray(lo, float), np.asarray(hi, float) - sb]))
    ax.errorbar(P, sb, yerr=err, fmt="o-", capsize=3)
    ax.set_xlabel("P = N_stable / N_total")
    ax.set_ylabel(r"$\sigma_b$ (edge force / $H_0$) [$\kappa$]")
    return fig


def rate_figure(curves: dict[float, dict]):
    r""":math:`\varepsilon_b(V)` (mean and standard error) for each P, log x axis.

    A curve may carry ``"end_strain"`` (per rate): where no realisation fractured by
    then, an open triangle marks that lower bound.
    """
    plt = _agg()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for k, (P, c) in enumerate(sorted(curves.items())):
        n = np.maximum(np.asarray(c["n_fractured"], float), 1)
        ax.errorbar(c["rate"], c["fracture_strain_mean"],
                    yerr=np.asarray(c["fracture_strain_std"]) / np.sqrt(n), fmt="o-",
                    capsize=3, color=f"C{k}", label=f"P = {P:g}")
        if "end_strain" in c:
            none = np.asarray(c["n_fractured"]) == 0
            ax.plot(np.asarray(c["rate"])[none], np.asarray(c["end_strain"])[none], "^",
                    mfc="none", ms=9, color=f"C{k}",
                    label=f"P = {P:g}: none fractured by then" if none.any() else None)
    ax.set_xscale("log")
    ax.set_xlabel(r"pulling speed V [$d/\tau$]")
    ax.set_ylabel(r"fracture strain $\varepsilon_b$")
    ax.legend()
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
