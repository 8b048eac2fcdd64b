r"""A fast setting against the default, seed by seed: the paired fracture strains of the
validation (:func:`nanogel_jax.experiments.validation.validation_table`)."""

from __future__ import annotations

import numpy as np

from .figures import _agg


def validation_figure(rows: list[dict], setting: str, near: float = 0.025):
    r"""One panel per sample and pulling speed: each seed's fracture strain
    :math:`\varepsilon_b` under ``setting`` (y) against the default's (x), both P.

    A seed on the diagonal fractured at the default's record; the band is
    :math:`\pm` ``near``. Members that outlasted the comparison's end strain sit at it
    (open markers). Each panel's title gives, per P, the paired seeds, the relative
    difference of the means with its 95% interval and both verdicts (fracture strain,
    stress below yield).

    ``rows``: rows of ``validation_table`` (``setting``, ``sample``, ``V``, ``P``,
    ``eps_b_pairs``, ``compared_to_strain``, ``relative_difference``, ``ci95``,
    ``fracture_strain``, ``stress_below_yield``); those of ``setting`` are drawn.
    """
    mine = [r for r in rows if r["setting"] == setting]
    if not mine:
        raise ValueError(f"setting: no rows of {setting!r}; the rows have "
                         f"{sorted({r['setting'] for r in rows})}")
    # one panel per sample and speed, the smaller sample first, the faster pull first
    checks = sorted({(r["sample"], r["V"]) for r in mine},
                    key=lambda c: (np.prod([int(n) for n in c[0].split("x")]), -c[1]))
    plt = _agg()
    fig, axes = plt.subplots(1, len(checks), figsize=(3.3 * len(checks), 4.2), squeeze=False)
    for ax, (sample, V) in zip(axes[0], checks, strict=True):
        lo, hi = np.inf, -np.inf
        lines = [f"{sample}, V = {V:g} d/tau"]
        here = (r for r in mine if r["sample"] == sample and r["V"] == V)
        for k, r in enumerate(sorted(here, key=lambda r: r["P"])):
            fast, ref = (np.asarray(x, float) for x in r["eps_b_pairs"])
            end = r["compared_to_strain"]
            held = (fast >= end) | (ref >= end) if end is not None else np.zeros_like(fast, bool)
            ci = r["ci95"]
            rel = 100 * r["relative_difference"]
            lines.append(f"P = {r['P']:g}, {fast.size} seeds: {rel:+.1f}% "
                         f"[{100 * ci[0]:+.1f}, {100 * ci[1]:+.1f}]\n{r['fracture_strain']}, "
                         f"stress {r['stress_below_yield']}")
            ax.plot(ref[~held], fast[~held], "o", ms=4, alpha=0.6, color=f"C{k}",
                    label=f"P = {r['P']:g}")
            if held.any():
                ax.plot(ref[held], fast[held], "o", ms=6, mfc="none", color=f"C{k}")
            lo, hi = min(lo, fast.min(), ref.min()), max(hi, fast.max(), ref.max())
        pad = 0.05 * (hi - lo) + 1e-3
        grid = np.array([lo - pad, hi + pad])
        ax.plot(grid, grid, "k-", lw=0.8)
        ax.fill_between(grid, grid - near, grid + near, color="0.85", lw=0, zorder=0)
        ax.set_xlim(*grid)
        ax.set_ylim(*grid)
        ax.set_aspect("equal")
        ax.set_title("\n".join(lines), fontsize=7)
        ax.set_xlabel(r"$\varepsilon_b$, default (RK4, dt = 0.01)")
    axes[0][0].legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel(rf"$\varepsilon_b$, {setting}")
    # two lines, so that the title fits over a figure of one or two panels
    fig.suptitle(f"{setting} against the default, paired seeds\n(band: $\\pm${near:g}; "
                 "open: outlasted the compared strain)", fontsize=9)
    return fig
