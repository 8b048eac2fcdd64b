r"""Observables recorded along a run: pure functions ``(model, state, params) -> array``.

Every observable works on one realisation (the driver vmaps it for batches). A scene
records only what it asks for; nothing else is computed.

Stress normalisation (used wherever a stress is reported): engineering stress
:math:`\sigma = -\sum_{i \in \text{right edge}} F^{net}_{i,x} / H_0`, the x-component
of the network force on the clamped right-edge nodes (minus: tension is positive),
divided by the undeformed height :math:`H_0` (top-most minus bottom-most node y), in
units of :math:`\kappa`. Strain :math:`\varepsilon = (L - L_0)/L_0` with ``L`` the mean
x of the right-edge nodes minus that of the left-edge nodes.
"""

from __future__ import annotations

import jax.numpy as jnp

from . import potentials
from .analysis.fracture import fractured
from .state import bond_counts


def time(model, state, params):
    return state.step.astype(state.positions.dtype) * params.dt


def n_total(model, state, params):
    return bond_counts(state.bonds)["total"]


def n_stable(model, state, params):
    return bond_counts(state.bonds)["stable"]


def n_labile(model, state, params):
    return bond_counts(state.bonds)["labile"]


def energy(model, state, params):
    return model.energy(state.positions, state.bonds, params)


def positions(model, state, params):
    return state.positions


def connected(model, state, params):
    return state.bonds.connected()


def strain(model, state, params):
    t = model.topology
    x = state.positions[..., 0]
    length = jnp.mean(x[t.right_edge]) - jnp.mean(x[t.left_edge])
    return length / t.length0 - 1.0


def stress(model, state, params):
    t = model.topology
    f = potentials.network_forces(state.positions, state.bonds, params, model.excluded_volume)
    return -jnp.sum(f[..., 0][t.right_edge]) / t.height0


OBSERVABLES = {
    "time": time,
    "n_total": n_total,
    "n_stable": n_stable,
    "n_labile": n_labile,
    "energy": energy,
    "positions": positions,
    "connected": connected,
    "strain": strain,
    "stress": stress,
    "fractured": fractured,
}


def get(names):
    """The observable functions called ``names`` (a tuple of keys of ``OBSERVABLES``)."""
    unknown = [n for n in names if n not in OBSERVABLES]
    if unknown:
        raise ValueError(f"unknown observable(s) {unknown}; choose from {sorted(OBSERVABLES)}")
    return {n: OBSERVABLES[n] for n in names}
