"""Plots of gLSM (gel particle) scene results versus t/tau_R (bare matplotlib figures
saved as PNG; no pyplot state, the session's backend is left as it is)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure


def _saved(fig, ax, result: dict, ylabel: str, path) -> Path:
    ax.set(xlabel="t / tau_R", ylabel=ylabel,
           title=f"{result['scene']} ({result['energy_form']})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return Path(path)


def plot_creep(result: dict, path: str | Path) -> Path:
    """Strain vs t/tau_R with the relaxed (long-time) and glassy static strains."""
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    ax.plot(result["t_over_tau_R"], result["strain"], label="strain")
    ax.axhline(result["strain_relaxed"], ls="--", c="k", label="relaxed equilibrium")
    ax.axhline(result["strain_glassy"], ls=":", c="gray", label="glassy (memory frozen)")
    return _saved(fig, ax, result, "strain", path)


def plot_relaxation(result: dict, path: str | Path) -> Path:
    """Holding force vs t/tau_R, with the analytic curve when there is one."""
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    ax.plot(result["t_over_tau_R"], result["force"], label="simulated")
    if "force_analytic" in result:
        ax.plot(result["t_over_tau_R"], result["force_analytic"], "k--", label="analytic")
    ax.axhline(result["force_relaxed"], ls=":", c="gray", label="relaxed limit")
    return _saved(fig, ax, result, "holding force", path)
