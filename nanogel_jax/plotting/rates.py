r"""Fracture strain against pulling speed, :math:`\varepsilon_b(V)`."""

from __future__ import annotations

import numpy as np

from ..units import labels
from .figures import _agg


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
            for V, r in zip(rate, members, strict=True):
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
                               (n - fractured)[censored], strict=True):
                ax.annotate(str(m), (V, e), textcoords="offset points", xytext=(6, -3),
                            fontsize=7, color=color)
    ax.set_xscale("log")
    ax.set_xlabel(f"pulling speed V [{labels(units, tex=True)['speed']}]")
    ax.set_ylabel(r"fracture strain $\varepsilon_b$")
    dots = any("fracture_strain" in c for c in curves.values())
    ax.legend(fontsize=8, title="mean $\\pm$ standard error (sem) over the fractured"
              + ("; dots: each realisation" if dots else ""), title_fontsize=7)
    return fig
