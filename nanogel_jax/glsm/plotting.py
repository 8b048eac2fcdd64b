"""Plots of gLSM scene results versus t/tau_R (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_creep(result: dict, path: str | Path) -> Path:
    """Strain vs t/tau_R with the relaxed (long-time) and glassy static strains."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(result["t_over_tau_R"], result["strain"], label="strain")
    ax.axhline(result["strain_relaxed"], ls="--", c="k", label="relaxed equilibrium")
    ax.axhline(result["strain_glassy"], ls=":", c="gray", label="glassy (memory frozen)")
    ax.set(xlabel="t / tau_R", ylabel="strain", title=f"{result['scene']} ({result['energy_form']})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def plot_relaxation(result: dict, path: str | Path) -> Path:
    """Holding force vs t/tau_R, with the analytic curve when there is one."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(result["t_over_tau_R"], result["force"], label="simulated")
    if "force_analytic" in result:
        ax.plot(result["t_over_tau_R"], result["force_analytic"], "k--", label="analytic")
    ax.axhline(result["force_relaxed"], ls=":", c="gray", label="relaxed limit")
    ax.set(xlabel="t / tau_R", ylabel="holding force",
           title=f"{result['scene']} ({result['energy_form']})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
