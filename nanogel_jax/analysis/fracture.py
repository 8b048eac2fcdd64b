r"""Fracture detection: is the left edge still joined to the right edge by bonds?

Units are the vertices of a graph whose edges are the connected inter-unit bonds (a
unit's own springs never break, so a unit is one vertex). Connected components are
found by min-label propagation with pointer jumping,

.. math:: \ell_u \leftarrow \min\bigl(\ell_u, \min_{v \sim u} \ell_v\bigr),\qquad
          \ell_u \leftarrow \ell_{\ell_u},

iterated in a ``lax.while_loop`` until no label changes (jit/vmap-able; the gathers use
the per-node incident lists, no scatter). The sample has fractured when no component
contains both a unit of the first column and a unit of the last column.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..lattice import N_PERIM
from ..potentials import take


def component_labels(bonds, n_units: int):
    """Smallest unit index of each unit's connected component, ``(n_units,)`` int32."""
    M = bonds.incident_capacity
    C = bonds.capacity
    conn = jnp.concatenate([bonds.connected(), jnp.zeros(1, bool)])
    slot_i = jnp.concatenate([bonds.i, jnp.zeros(1, jnp.int32)]) // N_PERIM
    slot_j = jnp.concatenate([bonds.j, jnp.zeros(1, jnp.int32)]) // N_PERIM
    node_unit = jnp.arange(n_units * N_PERIM, dtype=jnp.int32) // N_PERIM
    # partner unit of every incident entry (or the node's own unit where not connected)
    partners = []
    for m in range(M):
        s = bonds.incident[m]
        other = jnp.where(take(slot_i, s) == node_unit, take(slot_j, s), take(slot_i, s))
        partners.append(jnp.where(take(conn, s) & (s < C), other, node_unit))

    def sweep(labels):
        best = labels[node_unit]
        for p in partners:
            best = jnp.minimum(best, take(labels, p))
        new = jnp.minimum(labels, best.reshape(n_units, N_PERIM).min(axis=1))
        return take(new, new)  # pointer jumping

    def cond(carry):
        labels, changed = carry
        return changed

    def body(carry):
        labels, _ = carry
        new = sweep(labels)
        return new, jnp.any(new != labels)

    labels0 = jnp.arange(n_units, dtype=jnp.int32)
    labels, _ = jax.lax.while_loop(cond, body, (labels0, jnp.array(True)))
    return labels


def edges_connected(labels, topology):
    """True if some component holds a first-column unit and a last-column unit."""
    left = np.nonzero(topology.unit_col == 0)[0]
    right = np.nonzero(topology.unit_col == topology.cols - 1)[0]
    return jnp.any(labels[left][:, None] == labels[right][None, :])


def fractured(model, state, params):
    """Observable: no bonded path joins the left edge to the right edge."""
    labels = component_labels(state.bonds, model.topology.n_units)
    return ~edges_connected(labels, model.topology)
