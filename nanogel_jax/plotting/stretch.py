r"""Stress-strain of a stretch with :math:`P(\varepsilon)` and :math:`s(\varepsilon)`."""

from __future__ import annotations

import numpy as np

from ..units import labels
from .figures import _agg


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
