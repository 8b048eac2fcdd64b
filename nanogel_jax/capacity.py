"""Fixed capacities of a state: the bond slots, the incident entries per node, the
unit neighbours and the force list (its entries and its entries per node), grown on the
host when a run overflows one of them, and a state padded to the capacities of another
so that both can share a batch.

jax-md's ``allocate`` cannot run under ``jit``/``vmap`` (jax-md issues 101, 192), so the
driver (:mod:`nanogel_jax.simulate`) turns an overflow bit into :func:`grow` here and
reruns its chunk. Empty slots, zero-signed incident entries, empty force-list entries
and the neighbour list's fill index add nothing to any force or draw: a larger capacity
changes no number.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

from . import candidates
from .incident import incident_lists, list_forces
from .model import Model
from .state import (
    FORCE_LIST_OVERFLOW,
    INCIDENT_OVERFLOW,
    NEIGHBOUR_OVERFLOW,
    SLOT_OVERFLOW,
    NetworkState,
)


def capacities(state: NetworkState) -> tuple:
    """``(slots, incident entries per node, unit neighbours, force-list entries, its
    entries per node)`` of a state or a batch (the last two ``None`` for a table
    without a force list)."""
    b = state.bonds
    return (b.capacity, b.incident_capacity, state.neighbours.idx.shape[-1],
            b.force_capacity, b.force_incident_capacity)


def _resized(bonds, slots: int, incident: int, batch: tuple, force: int | None = None,
             force_incident: int | None = None) -> Any:
    """``bonds`` padded with empty slots to ``slots``, its incident lists rebuilt with
    ``incident`` entries per node and its force list with ``force`` entries and
    ``force_incident`` per node (default: as they are)."""
    pad = [(0, 0)] * len(batch) + [(0, slots - bonds.capacity)]
    fields = ("i", "j", "occupied", "weight", "labile", "bonded", "rank_i", "rank_j")
    bonds = bonds.replace(**{f: jnp.pad(getattr(bonds, f), pad) for f in fields})
    force = bonds.force_capacity if force is None else force
    force_incident = (bonds.force_incident_capacity if force_incident is None
                      else force_incident)

    def lists(b):
        inc, sign, ri, rj, _ = incident_lists(b.i, b.j, b.occupied, b.incident.shape[-1],
                                              incident)
        b = b.replace(incident=inc, incident_sign=sign.astype(b.weight.dtype), rank_i=ri,
                      rank_j=rj)
        return list_forces(b, force, force_incident)[0]

    for _ in batch:
        lists = jax.vmap(lists)
    return lists(bonds)


def grow(model: Model, state: NetworkState, error: int) -> NetworkState:
    """Enlarge whichever capacity ``error`` says overflowed (host side, outside ``jit``).

    A full force list grows by a quarter of the slots (at most to all of them) and by 2
    entries per node (at most to the incident capacity): both overflows share one bit.
    """
    bonds = state.bonds
    batch = state.step.shape  # () or (B,)
    C = bonds.capacity
    C += max(64, 64 * math.ceil(0.5 * C / 64)) if error & SLOT_OVERFLOW else 0
    M = bonds.incident_capacity + (4 if error & INCIDENT_OVERFLOW else 0)
    F, Mf = bonds.force_capacity, bonds.force_incident_capacity
    if F is not None and error & FORCE_LIST_OVERFLOW:
        F = min(C, F + max(64, 64 * math.ceil(0.25 * C / 64)))
        Mf = min(M, Mf + 2)
    if error & (SLOT_OVERFLOW | INCIDENT_OVERFLOW | FORCE_LIST_OVERFLOW):
        bonds = _resized(bonds, C, M, batch, F, Mf)
    neighbours = state.neighbours
    if error & NEIGHBOUR_OVERFLOW:
        centres = state.positions.reshape((-1,) + state.positions.shape[-3:])[0, :, 0, :]
        extra = max(4, neighbours.idx.shape[-1] // 2)
        fresh = candidates.allocate_unit_neighbours(model.neighbor_fn, centres, extra)
        neighbours = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, batch + x.shape), fresh)
    return state.replace(bonds=bonds, neighbours=neighbours)


def fit_capacities(model: Model, state: NetworkState, target: tuple):
    """``state`` (one realisation or a batch) padded to ``target`` capacities (as
    :func:`capacities`), each at least its own: empty slots, zero-signed incident
    entries, empty force-list entries and the list's fill index add nothing to any force
    or draw, so the numbers of a run do not change (realisations of one batch need one
    shape)."""
    C, M, K, F, Mf = (b if a is None else a if b is None else max(a, b)
                      for a, b in zip(target, capacities(state), strict=True))
    bonds, neighbours = state.bonds, state.neighbours
    if (C, M, F, Mf) != (bonds.capacity, bonds.incident_capacity, bonds.force_capacity,
                         bonds.force_incident_capacity):
        bonds = _resized(bonds, C, M, state.step.shape, F, Mf)
    if K > neighbours.idx.shape[-1]:
        pad = [(0, 0)] * (neighbours.idx.ndim - 1) + [(0, K - neighbours.idx.shape[-1])]
        neighbours = dataclasses.replace(
            neighbours, idx=jnp.pad(neighbours.idx, pad,
                                    constant_values=model.topology.n_units),
            max_occupancy=K)
    return state.replace(bonds=bonds, neighbours=neighbours)
