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


# --- scene observables (appended; the ones above are unchanged) -----------------------


def drag_stress(model, state, params):
    r"""Viscous drag carried by the free nodes, in the stress normalisation above.

    .. math:: \sigma_{drag} = -\sum_{i\ \text{free}} F^{net}_{i,x} / H_0
              = -\sum_{i\ \text{free}} \dot x_{i} / (\mu H_0)

    (overdamped free nodes move with :math:`\dot x = \mu F`, so this is their total
    friction force). By force balance it is the stress at the moving (left) clamp
    minus the stress at the fixed (right) clamp: the part of the pulling force the
    drag, not the network, takes. Scalar.
    """
    t = model.topology
    f = potentials.network_forces(state.positions, state.bonds, params, model.excluded_volume)
    free = ~(t.left_edge | t.right_edge)
    return -jnp.sum(f[..., 0][free]) / t.height0


def stable_fraction(model, state, params):
    r""":math:`P = N_{stable} / N_{total}` of the connected bonds (NaN-free: 0 if none)."""
    c = bond_counts(state.bonds)
    return c["stable"] / jnp.maximum(c["total"], 1)


def labile_capacity(model, state, params, n_stable):
    r"""Most labile bonds the valence cap permits, :math:`N_{labile}^{max}`.

    Reading ``chemistry="any"`` (every pair may form a labile bond):

    .. math:: N_{labile}^{max} = \lfloor N_p\, v_{inter} / 2 \rfloor - N_{stable}

    every perimeter node holds at most ``inter_valence`` inter-unit bonds, each bond
    uses two of them, and each stable bond takes one of those places. Reading
    ``"pair"`` (only labile-typed pairs form), per perimeter node :math:`n` with
    :math:`S_n` connected stable bonds and :math:`L_n` labile-typed pairs closer than
    :math:`r_c`:

    .. math:: N_{labile}^{max} = \Bigl\lfloor \tfrac12 \sum_n
              \min(v_{inter} - S_n,\, L_n) \Bigr\rfloor

    (a labile bond takes a free place and a labile pair at each end; this bound is
    reached when the labile pairs can all be matched, and it grows as the sample
    rearranges and brings new labile pairs within reach).
    """
    t = model.topology
    if model.chemistry == "any":
        return t.n_perimeter * t.inter_valence // 2 - n_stable
    bonds = state.bonds
    r = potentials.slot_components(state.positions, bonds)[2]
    conn = bonds.connected()
    stable = jnp.concatenate([(conn & ~bonds.labile).astype(jnp.int32), jnp.zeros(1, jnp.int32)])
    pairs = jnp.concatenate([(bonds.occupied & bonds.labile & (r < params.r_cut))
                             .astype(jnp.int32), jnp.zeros(1, jnp.int32)])
    per_node = [(potentials.take(stable, bonds.incident[m]), potentials.take(pairs,
                                                                            bonds.incident[m]))
                for m in range(bonds.incident_capacity)]
    S = sum(a for a, _ in per_node)
    L = sum(b for _, b in per_node)
    return jnp.sum(jnp.maximum(jnp.minimum(t.inter_valence - S, L), 0)) // 2


def labile_saturation(model, state, params):
    r"""Labile saturation :math:`s = N_{labile} / N_{labile}^{max}` (see ``labile_capacity``;
    0 where nothing labile may form)."""
    c = bond_counts(state.bonds)
    return c["labile"] / jnp.maximum(labile_capacity(model, state, params, c["stable"]), 1)


OBSERVABLES.update({
    "drag_stress": drag_stress,
    "stable_fraction": stable_fraction,
    "labile_saturation": labile_saturation,
})


# --- gradient observables (appended) ----------------------------------------------------


def bonded_pair_length(model, state, params):
    r"""Distance of every once-bonded pair, 0 for the other slots, ``(C,)``.

    With excluded volume off, only once-bonded pairs carry force (connected: the LSM
    spring, broken: the repulsion), and that force jumps at :math:`r_c`. A run in which
    no pair bonded at two consecutive records is on different sides of ``r_cut`` at
    them (recorded every step) has no force discontinuity, so pathwise gradients
    through it are exact.
    """
    _, r = potentials.slot_vectors(state.positions, state.bonds)
    return jnp.where(state.bonds.occupied & state.bonds.bonded, r, 0.0)


def expected_bonds(model, state, params):
    r"""Sum of the connected weights :math:`\sum_s w_s` (the bond count for 0/1 weights;
    the expected count for the relaxed, mean-field bonds)."""
    return jnp.sum(jnp.where(state.bonds.occupied, state.bonds.weight, 0.0))


OBSERVABLES.update({
    "bonded_pair_length": bonded_pair_length,
    "expected_bonds": expected_bonds,
})
