r"""The gather layout of the slot table: every node's incident slots, and the force list.

The forces and the kinetics' per-node sums gather, never scatter: each perimeter node
lists its incident slots (:func:`incident_lists`, rebuilt at every candidate refresh),
and its sum over a per-slot quantity is one 1-D gather per entry
(``potentials.gather_incident``).

Without excluded volume only a connected or once-bonded slot exerts a force (about half
of the slots of a prepared sample), so the motion of an integrator with two stages or
more sums its forces over a shorter list of those slots with incident lists of their own
(:func:`force_lists`, :func:`force_table`), rebuilt with the incident lists and whenever
a step's events bond a pair for the first time (:func:`relist_if_changed`). Every node
meets its listed slots in the order of its full incident list, so a force evaluated
alone is bit for bit that of the whole table.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import potentials
from .state import FORCE_LIST_OVERFLOW, BondTable


def _stable_order(key, n_keys: int):
    """``argsort(key, stable=True)`` for integer keys in ``[0, n_keys)``.

    One sort of the packed value ``key * n + position`` (positions break ties in order),
    unpacked by ``% n``: XLA's CPU sort of one int32 array is ~5x faster than the
    two-operand stable argsort (benchmarks/NOTES.md). Falls back to argsort where the
    packed value would not fit in int32.
    """
    n = key.shape[0]
    if n_keys * n >= 2**31:
        return jnp.argsort(key, stable=True)
    packed = key.astype(jnp.int32) * n + jnp.arange(n, dtype=jnp.int32)
    return jnp.sort(packed) % n


def incident_lists(i, j, occupied, n_perimeter: int, capacity: int):
    """Per-node incident slot lists from the slot endpoints (jit-able, no Python loops).

    Returns ``(incident[M, Np], incident_sign[M, Np], rank_i[C], rank_j[C], overflow)``.
    Entry ``m`` of node ``p`` is ``incident[m, p]`` (rows contiguous, so each of the ``M``
    gathers reads one row); empty entries hold ``C`` (one past the last slot) and
    ``sign`` is ``+1`` where the node is the slot's ``j`` end, ``-1`` at its ``i`` end.
    ``rank_i[s]`` is the entry of slot ``s`` in the list of node ``i[s]``.
    """
    C = i.shape[0]
    ends = jnp.concatenate([i, j])
    slot = jnp.concatenate([jnp.arange(C, dtype=jnp.int32), jnp.arange(C, dtype=jnp.int32)])
    sign = jnp.concatenate([-jnp.ones(C), jnp.ones(C)])
    valid = jnp.concatenate([occupied, occupied])
    key = jnp.where(valid, ends, n_perimeter)
    order = _stable_order(key, n_perimeter + 1)
    sorted_key = key[order]
    position = jnp.arange(2 * C, dtype=jnp.int32)
    # where each key's run starts in the sorted order (a scatter-min: one kernel, not
    # the loop of a searchsorted)
    start = jnp.full(n_perimeter + 1, 2 * C, jnp.int32).at[sorted_key].min(position)
    rank_sorted = position - start[sorted_key]
    rank = jnp.zeros(2 * C, jnp.int32).at[order].set(rank_sorted)
    overflow = jnp.any(valid & (rank >= capacity))
    col = jnp.where(valid & (rank < capacity), ends, n_perimeter)  # out of range: dropped
    incident = (
        jnp.full((capacity, n_perimeter), C, jnp.int32).at[rank, col].set(slot, mode="drop")
    )
    incident_sign = jnp.zeros((capacity, n_perimeter)).at[rank, col].set(sign, mode="drop")
    rank = jnp.minimum(rank, capacity - 1)  # in range even on overflow (then flagged)
    return incident, incident_sign, rank[:C], rank[C:], overflow


def exerts_force(bonds: BondTable):
    """Slots that can exert a force without excluded volume: occupied, and connected
    (weight not 0) or once bonded (``potentials.slot_force`` is 0 for every other)."""
    return bonds.occupied & (bonds.bonded | (bonds.weight != 0))


def force_lists(i, j, listed, n_perimeter: int, capacity: int, incident_capacity: int):
    """The force list of the slots ``listed`` (jit-able): ``(force_slot[F], force_i[F],
    force_j[F], force_incident[Mf, Np], force_sign[Mf, Np], overflow)``.

    ``force_slot`` holds the listed slots in ascending order (``C`` past the last),
    ``force_i``, ``force_j`` their nodes (0 past the last), and its incident lists are
    :func:`incident_lists` of the listed pairs, so every node meets its listed slots in
    the order of its full incident list (its ``i`` ends, then its ``j`` ends, each by slot
    index): the per-node sums of the forces add the same non-zero terms in the same
    order, bit for bit.
    """
    C = i.shape[0]
    slot = jnp.nonzero(listed, size=capacity, fill_value=C)[0].astype(jnp.int32)
    held = slot < C
    at = jnp.minimum(slot, C - 1)
    fi, fj = jnp.where(held, i[at], 0), jnp.where(held, j[at], 0)
    incident, sign, _, _, over = incident_lists(fi, fj, held, n_perimeter, incident_capacity)
    return slot, fi, fj, incident, sign, over | (jnp.sum(listed) > capacity)


def list_forces(bonds: BondTable, capacity: int | None = None,
                incident_capacity: int | None = None):
    """``bonds`` with its force list rebuilt from its slots (capacities: its own unless
    given); returns ``(bonds, overflow)``. A table without a force list is returned
    as it is."""
    capacity = bonds.force_capacity if capacity is None else capacity
    incident_capacity = (bonds.force_incident_capacity if incident_capacity is None
                         else incident_capacity)
    if capacity is None:
        return bonds, jnp.array(False)
    listed = exerts_force(bonds)
    slot, fi, fj, incident, sign, over = force_lists(bonds.i, bonds.j, listed,
                                                     bonds.incident.shape[-1], capacity,
                                                     incident_capacity)
    return bonds.replace(listed=listed, force_slot=slot, force_i=fi, force_j=fj,
                         force_incident=incident,
                         force_sign=sign.astype(bonds.weight.dtype)), over


def relist_if_changed(bonds: BondTable, batch_axis: str | None = None):
    """Rebuild the force list when the slots that exert a force are no longer those it
    holds (a step's events bonded a pair for the first time; rare). Under ``vmap`` with
    ``batch_axis`` the batch rebuilds when any member needs it (one branch; a list
    rebuilt from the slots it holds is the same list). Returns ``(bonds, error_bits,
    relisted)``, ``relisted`` a scalar shared by the batch."""
    if bonds.force_slot is None:
        return bonds, jnp.int32(0), jnp.array(False)
    changed = jnp.any(exerts_force(bonds) != bonds.listed)
    if batch_axis is not None:
        changed = jax.lax.psum(changed.astype(jnp.int32), batch_axis) > 0

    def relist(b):
        b, over = list_forces(b)
        return b, jnp.where(over, FORCE_LIST_OVERFLOW, 0).astype(jnp.int32)

    bonds, err = _maybe(changed, relist, (bonds, jnp.int32(0)))
    return bonds, err, changed


def _maybe(predicate, fn, carry):
    """``fn(carry[0])`` (a ``(bonds, error_bits)`` pair, as ``carry``) where the scalar
    ``predicate`` holds, else ``carry``: a loop of zero or one pass, whose carry is
    updated in place (a ``lax.cond`` copies what its untaken branch passes through, the
    four arrays of the force list twice a step; benchmarks/NOTES.md 30)."""
    def body(c):
        return False, fn(c[1][0])

    return jax.lax.while_loop(lambda c: c[0], body, (predicate, carry))[1]


def relist_held(bonds: BondTable, relisted, held, batch_axis: str | None = None):
    """The force list of a step that relisted (``relisted``, shared by the batch) and then
    was held (``held``: frozen, or an error bit set; its weights are already back to
    those of the step's start): rebuilt from those slots, it is the list the step
    started with, since a list is a function of its slots. Under ``vmap`` with
    ``batch_axis`` the batch rebuilds as one (a list rebuilt from the slots it holds is
    the same list)."""
    again = relisted & held
    if batch_axis is not None:
        again = jax.lax.psum(again.astype(jnp.int32), batch_axis) > 0
    return _maybe(again, lambda b: (list_forces(b)[0], jnp.int32(0)), (bonds, jnp.int32(0)))[0]


def force_table(bonds: BondTable) -> BondTable:
    """The slots of the force list as a table of their own (``F`` slots, all listed):
    what ``potentials.network_forces`` needs to give the forces of ``bonds`` without
    excluded volume (bit for bit, evaluated alone; inside a compiled step XLA may fuse
    a multiply-add differently, changing the last bit), over about half the slots and a
    few incident entries per node. Its ranks are not kept (zeros). A table without a
    force list is returned as it is."""
    if bonds.force_slot is None:
        return bonds
    s = bonds.force_slot

    def at(x, fill):
        return potentials.take_padded(x, s, fill)

    held = s < bonds.capacity
    zeros = jnp.zeros(s.shape, jnp.int32)
    return BondTable(
        i=bonds.force_i, j=bonds.force_j, occupied=held, weight=at(bonds.weight, 0),
        labile=at(bonds.labile, False), bonded=at(bonds.bonded, False),
        incident=bonds.force_incident, incident_sign=bonds.force_sign, rank_i=zeros,
        rank_j=zeros)


__all__ = [
    "incident_lists",
    "exerts_force",
    "force_lists",
    "list_forces",
    "relist_if_changed",
    "relist_held",
    "force_table",
]
