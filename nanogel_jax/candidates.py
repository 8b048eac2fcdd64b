r"""Candidate pairs for new bonds: the slot table, its incident lists, and their refresh.

Which pairs may form a bond (docs/model.md s.2, open point; default): any two perimeter
nodes of different units closer than :math:`r_c` that both have free valence. The
slot table holds every such pair closer than :math:`r_c + \text{skin}` (so that pairs
drifting into range between refreshes are already there), every bonded or
once-bonded pair, and nothing else. It is refreshed inside the compiled loop once a
node has moved more than skin/2 since the last refresh (:func:`refresh_if_moved`,
which keeps the set exact) from a jax-md neighbour list of unit centres (allocated
once on the host, updated under ``jit``): units whose centres are closer than
:math:`2 \cdot 1.25\Delta + r_c + \text{skin}` contribute their 36 perimeter pairs.

Every refresh rebuilds the incident lists and the force list of the table
(:mod:`nanogel_jax.incident`).

Overflows (more candidates than free slots, more slots at a node than its incident
capacity, a unit with more neighbours than the list holds, more force-exerting slots
than the force list holds) set error bits in the state; the driver grows the capacity
on the host and retries. Nothing is dropped silently.
"""

from __future__ import annotations

import contextlib
import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from . import potentials
from .incident import incident_lists, list_forces
from .jaxmd import partition
from .lattice import N_PERIM, Topology
from .state import (
    FORCE_LIST_OVERFLOW,
    INCIDENT_OVERFLOW,
    NEIGHBOUR_OVERFLOW,
    SLOT_OVERFLOW,
    BondTable,
)

# A perimeter node is assumed within UNIT_RADIUS of its centre when finding unit pairs.
UNIT_RADIUS = 1.25
# The unit neighbour list holds the unit pairs within unit_cutoff + UNIT_SKIN and is
# rebuilt only once a unit centre has moved more than UNIT_SKIN/2 since its last build.
UNIT_SKIN = 1.0


def unit_cutoff(r_cut: float, skin: float) -> float:
    """Centre distance below which two units may hold a candidate pair."""
    return 2.0 * UNIT_RADIUS + r_cut + skin


def _centre_distance(Ra, Rb, **unused):
    """Free-space distance of two centres, its squares summed component by component:
    ``space.free()``'s displacement would have jax-md sum them over the last axis, a
    reduction over 2 numbers that the CPU runs as a library call (YNNPACK), most of the
    time of a rebuild of the unit neighbour list."""
    d = Ra - Rb
    return jnp.sqrt(sum(d[..., k] * d[..., k] for k in range(d.shape[-1])))


def unit_neighbor_fn(r_cut: float, skin: float) -> partition.NeighborListFns:
    r"""jax-md dense neighbour list over unit centres (free space, no cell list), with
    its own Verlet skin: it lists the unit pairs closer than
    :func:`unit_cutoff` :math:`+ s_u` (:data:`UNIT_SKIN`, :math:`s_u = \Delta`) and
    its ``update`` rebuilds it only once a centre has moved more than :math:`s_u/2`
    since the last build, so between builds it still holds every pair within
    :func:`unit_cutoff` (with others, whose node pairs are out of range). The
    rebuild, all :math:`N_u^2` centre distances, is the dearest part of a refresh on
    the CPU (about 0.5 ms on 12x15, the rest of a refresh about 0.65 ms): the candidate
    refresh, due once a node has moved skin/2 = 0.1, mostly skips it (at a constant
    stress of 0.3 kappa_bond, five refreshes in six). The pairs a refresh inserts,
    and their order, are those of a list rebuilt every time (the node pairs of the
    listed unit pairs are taken in unit order, and the extra unit pairs contribute
    none)."""
    return partition.neighbor_list(
        _centre_distance,
        box=1.0,  # unused without a cell list
        r_cutoff=unit_cutoff(r_cut, skin),
        dr_threshold=UNIT_SKIN,
        capacity_multiplier=1.5,
        disable_cell_list=True,
        format=partition.Dense,
    )


@contextlib.contextmanager
def _int32_index_scatter():
    """Silence the FutureWarning jax-md's dense neighbour list raises under float64 when
    it is allocated or updated (it scatters int64 indices into its int32 index buffer;
    the indices of a sample fit int32, so nothing is lost)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="scatter inputs have incompatible types",
                                category=FutureWarning)
        yield


def allocate_unit_neighbours(neighbor_fn, centres, extra_capacity: int = 0):
    """``neighbor_fn.allocate(centres)`` (under float64 without jax-md's FutureWarning,
    :func:`_int32_index_scatter`)."""
    with _int32_index_scatter():
        return neighbor_fn.allocate(centres, extra_capacity=extra_capacity)


def first_true(mask, size: int):
    """``(index, count)``: the flat indices of the first ``size`` true entries of the 2-D
    ``mask`` (rows of at most 64), in order and 0 beyond the last, and the number of
    true entries; as ``jnp.nonzero(mask.ravel(), size=size, fill_value=0)[0]`` and
    ``mask.sum()``.

    Each row's entries are packed into two 32-bit words: entry ``t`` of the result is
    found by a binary search of ``t`` in the rows' running counts (of ``popcount``) and
    by a pass over the bits of its row. No prefix sum or scatter over every entry, which
    the CPU runs element by element: on the 1080 x 36 node pairs of a 12x15 refresh
    about 2.5 times faster.
    """
    R, W = mask.shape
    if W > 64:
        raise ValueError(f"first_true takes rows of at most 64 entries, got {W}")
    lo = min(W, 32)

    def word(bits):
        shifts = jnp.arange(bits.shape[1], dtype=jnp.uint32)
        return jnp.sum(bits.astype(jnp.uint32) << shifts, axis=1, dtype=jnp.uint32)

    words = (word(mask[:, :lo]), word(mask[:, lo:]))
    count = sum(jax.lax.population_count(w) for w in words).astype(jnp.int32)
    end = jnp.cumsum(count)  # true entries up to and including each row
    t = jnp.arange(size, dtype=jnp.int32)
    row = jnp.minimum(jnp.searchsorted(end, t, side="right").astype(jnp.int32), R - 1)
    rank = t - (end[row] - count[row])  # of entry t among its row's true entries
    bits = (words[0][row], words[1][row])
    seen, col = jnp.zeros(size, jnp.int32), jnp.zeros(size, jnp.int32)
    for b in range(W):
        bit = ((bits[b // 32] >> (b % 32)) & 1).astype(jnp.int32)
        col = jnp.where((bit == 1) & (seen == rank), b, col)
        seen = seen + bit
    # Taken once, however many kernels read the index: XLA copies cheap elementwise
    # work into each consumer (the two ends of a pair would each redo the pass over the
    # bits), but not a square root; sqrt, square and round give 0..63 back exactly.
    col = jnp.round(jnp.square(jnp.sqrt(col.astype(jnp.float32)))).astype(jnp.int32)
    return jnp.where(t < end[-1], row * W + col, 0), end[-1]


def table_from_pairs(
    topology: Topology,
    bonded_pairs: np.ndarray,
    candidate_pairs: np.ndarray,
    capacity: int,
    incident_capacity: int,
    dtype,
    force_capacity: int | None = None,
    force_incident_capacity: int | None = None,
) -> BondTable:
    """Slot table holding ``bonded_pairs`` (connected, labile) then the other candidates,
    with a force list of ``force_capacity`` entries and ``force_incident_capacity``
    entries per node (``None``: none, the table is used whole)."""
    bonded_pairs, candidate_pairs = (np.asarray(p, np.int64).reshape(-1, 2)
                                     for p in (bonded_pairs, candidate_pairs))
    n = topology.n_perimeter
    extra = candidate_pairs[~np.isin(candidate_pairs @ [n, 1], bonded_pairs @ [n, 1])]
    pairs = np.concatenate([bonded_pairs, extra]).astype(np.int32)
    n = len(pairs)
    if n > capacity:
        raise ValueError(f"slot capacity {capacity} is below the {n} pairs of the sample")
    pad = capacity - n
    i = np.concatenate([pairs[:, 0], np.zeros(pad, np.int32)])
    j = np.concatenate([pairs[:, 1], np.zeros(pad, np.int32)])
    occupied = np.arange(capacity) < n
    is_bond = np.arange(capacity) < len(bonded_pairs)
    table, overflow, force_overflow = _initial_table(
        jnp.asarray(i), jnp.asarray(j), jnp.asarray(occupied), jnp.asarray(is_bond),
        topology.n_perimeter, incident_capacity, jnp.dtype(dtype), force_capacity,
        force_incident_capacity)
    if bool(overflow):
        raise ValueError(f"incident capacity {incident_capacity} too small for the sample")
    if bool(force_overflow):
        raise ValueError(f"force_capacity {force_capacity} or force_incident_capacity "
                         f"{force_incident_capacity} too small for the sample's bonds")
    return table


@functools.partial(jax.jit, static_argnums=(4, 5, 6, 7, 8))
def _initial_table(i, j, occupied, is_bond, n_perimeter, incident_capacity, dtype,
                   force_capacity, force_incident_capacity):
    """The table of :func:`table_from_pairs` from its slot endpoints, with its incident
    lists and force list, and the two overflow flags: one compiled program per sample
    shape (integer work; run op by op it compiled some hundred small programs)."""
    inc, sign, ri, rj, overflow = incident_lists(i, j, occupied, n_perimeter,
                                                 incident_capacity)
    table = BondTable(i=i, j=j, occupied=occupied, weight=is_bond.astype(dtype),
                      labile=occupied, bonded=is_bond, incident=inc,
                      incident_sign=sign.astype(dtype), rank_i=ri, rank_j=rj)
    if force_capacity is None:
        return table, overflow, jnp.array(False)
    table, force_overflow = list_forces(table, force_capacity, force_incident_capacity)
    return table, overflow, force_overflow


def _with_incident(bonds: BondTable, occupied, **changes):
    """``bonds`` with ``changes`` and incident lists and force list rebuilt; returns
    ``(bonds, error_bits)``."""
    b = bonds.replace(occupied=occupied, **changes)
    M, Np = bonds.incident.shape
    incident, sign, rank_i, rank_j, overflow = incident_lists(b.i, b.j, occupied, Np, M)
    b, force_over = list_forces(b.replace(
        incident=incident, incident_sign=sign.astype(bonds.incident_sign.dtype),
        rank_i=rank_i, rank_j=rank_j))
    return b, (jnp.where(overflow, INCIDENT_OVERFLOW, 0)
               | jnp.where(force_over, FORCE_LIST_OVERFLOW, 0))


def refresh(bonds: BondTable, neighbours, positions, notch, r_keep, labile_of=None):
    r"""Refresh the candidate pairs of the slot table (jit-able; one realisation).

    Keeps every bonded or once-bonded slot and every candidate still closer than
    ``r_keep`` (:math:`r_c + \text{skin}`), drops the other candidates, and inserts the
    new perimeter pairs closer than ``r_keep`` (from unit pairs of the updated
    neighbour list, excluding the ``notch`` unit pair) into free slots in order.
    ``labile_of(i, j)`` gives the type of an inserted pair (``chemistry.new_pair_labile``;
    ``None``: every inserted pair is labile).

    Returns ``(bonds, neighbours, error_bits)``.
    """
    n_units = positions.shape[0]
    C = bonds.capacity
    with _int32_index_scatter():
        neighbours = neighbours.update(positions[:, 0, :])
    err = jnp.where(neighbours.did_buffer_overflow, NEIGHBOUR_OVERFLOW, 0)

    _, _, r_slot = potentials.slot_components(positions, bonds)
    keep = bonds.occupied & (bonds.bonded | (bonds.weight > 0) | (r_slot < r_keep))

    # Unit pairs (u, v > u) of the neighbour list, compacted; then their 36 node pairs,
    # pair k = 36 p + 6 a + b joining node a of unit pu[p] to node b of unit pv[p].
    S = neighbours.idx.shape[1]
    u = jnp.broadcast_to(jnp.arange(n_units)[:, None], (n_units, S))
    v = neighbours.idx
    pair_ok = (v > u) & (v < n_units)
    pair_ok &= ~(((u == notch[0]) & (v == notch[1])) | ((u == notch[1]) & (v == notch[0])))
    n_pairs = max(1, (n_units * S) // 2)
    sel, n_sel = first_true(pair_ok, n_pairs)
    sel_ok = jnp.arange(n_pairs) < n_sel
    pu, pv = u.reshape(-1)[sel], v.reshape(-1)[sel]
    # the two units' perimeters as rows (one gather of 12 numbers per unit pair, not
    # four of one number per node pair): the same differences, so the same pairs
    perim = positions[:, 1:, :]
    at_u, at_v = perim[pu], perim[pv]  # (n_pairs, 6, 2)
    dx = (at_v[:, None, :, 0] - at_u[:, :, None, 0]).reshape(-1)
    dy = (at_v[:, None, :, 1] - at_u[:, :, None, 1]).reshape(-1)
    in_range = jnp.repeat(sel_ok, N_PERIM * N_PERIM) & (dx * dx + dy * dy < r_keep * r_keep)
    # Every pair in range must end up in the table, so at most C of them: compact first.
    hit, n_hit = first_true(in_range.reshape(n_pairs, N_PERIM * N_PERIM), C)
    err |= jnp.where(n_hit > C, SLOT_OVERFLOW, 0)
    hit_ok = jnp.arange(C) < n_hit
    p, ab = hit // (N_PERIM * N_PERIM), hit % (N_PERIM * N_PERIM)
    ci = (N_PERIM * pu[p] + ab // N_PERIM).astype(jnp.int32)
    cj = (N_PERIM * pv[p] + ab % N_PERIM).astype(jnp.int32)

    # Already in the table? Compare with the kept partners in i's incident list.
    # all M entries at once: one 2-D gather, not M unrolled ones (fewer kernels to compile)
    s = jnp.take(bonds.incident, ci, axis=1)
    s_c = jnp.minimum(s, C - 1)
    partner = jnp.where(bonds.i[s_c] == ci, bonds.j[s_c], bonds.i[s_c])
    present = jnp.any((s < C) & keep[s_c] & (partner == cj), axis=0)
    new = hit_ok & ~present

    K = ci.shape[0]
    new_idx = jnp.nonzero(new, size=C, fill_value=K)[0]
    free_slot = jnp.nonzero(~keep, size=C, fill_value=C)[0]
    err |= jnp.where(jnp.sum(new) > jnp.sum(~keep), SLOT_OVERFLOW, 0)
    target = jnp.where(new_idx < K, free_slot, C)  # C is out of range: dropped
    src = jnp.minimum(new_idx, K - 1)

    def put(base, values):
        return base.at[target].set(values, mode="drop")

    new_labile = jnp.ones(C, bool) if labile_of is None else labile_of(ci[src], cj[src])

    new_bonds, list_err = _with_incident(
        bonds,
        occupied=put(keep, jnp.ones(C, bool)),
        i=put(jnp.where(keep, bonds.i, 0), ci[src]),
        j=put(jnp.where(keep, bonds.j, 0), cj[src]),
        weight=jnp.where(keep, bonds.weight, 0.0),
        labile=put(jnp.where(keep, bonds.labile, False), new_labile),
        bonded=jnp.where(keep, bonds.bonded, False),
    )
    err |= list_err
    return new_bonds, neighbours, err.astype(jnp.int32)


def refresh_if_moved(bonds: BondTable, neighbours, refreshed_at, positions, notch, r_keep,
                     skin: float, allowed, batch_axis: str | None = None, frozen=False,
                     labile_of=None):
    r""":func:`refresh` when a node has moved more than half the skin since the last one.

    The Verlet criterion: a pair outside :math:`r_c + \text{skin}` at the last refresh
    comes within :math:`r_c` only after one of its nodes moved more than
    :math:`\text{skin}/2`, so until then the candidate set is complete and the refresh
    would change nothing a bond can form on. Checked where ``allowed`` (a scalar bool,
    ``step % refresh_every == 0``); under ``vmap`` with ``batch_axis`` the refresh runs
    for the batch when any member has moved (one branch, not a select), and a member
    takes its new table only when it has moved itself, so a realisation refreshes at
    the steps it would alone and its numbers do not depend on the members it is
    batched with. A ``frozen`` realisation (stopped or failed) keeps its table.
    ``labile_of``: as in :func:`refresh`.

    Returns ``(bonds, neighbours, refreshed_at, error_bits)``.
    """
    own = moved_half_skin(positions, refreshed_at, skin)
    if batch_axis is None:  # alone: the refresh runs only where its table is taken
        def refresh_own(args):
            b, n, err = refresh(args[0], args[1], positions, notch, r_keep, labile_of)
            return b, n, positions, err.astype(jnp.int32)

        return jax.lax.cond(allowed & own & ~frozen, refresh_own,
                            lambda args: (*args, jnp.int32(0)),
                            (bonds, neighbours, refreshed_at))
    moved = jax.lax.psum(own.astype(jnp.int32), batch_axis) > 0
    keeps = frozen | ~own

    def do_refresh(args):
        b, n, err = refresh(args[0], args[1], positions, notch, r_keep, labile_of)
        new = jax.tree_util.tree_map(lambda o, x: jnp.where(keeps, o, x), args,
                                     (b, n, positions))
        return (*new, jnp.where(keeps, 0, err).astype(jnp.int32))

    def keep(args):
        return (*args, jnp.int32(0))

    return jax.lax.cond(allowed & moved, do_refresh, keep, (bonds, neighbours, refreshed_at))


def moved_half_skin(positions, refreshed_at, skin: float):
    """Whether a node of the realisation (the last three axes) has moved more than half
    the skin since the last refresh (the Verlet criterion of :func:`refresh_if_moved`)."""
    d = jax.lax.stop_gradient(positions - refreshed_at)
    # any(), not max(): a batched max-reduce is a separate library kernel on the CPU.
    return jnp.any(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] > (0.5 * skin) ** 2,
                   axis=(-2, -1))


def refresh_members(bonds: BondTable, neighbours, refreshed_at, positions, due, refresh_some,
                    group: int):
    r"""Refresh the members ``due`` (``(B,)`` bool) of a batch; the others keep theirs.

    The batched form of :func:`refresh_if_moved`. ``refresh_some(rows, bonds,
    neighbours) -> (bonds, neighbours, error_bits)`` refreshes the members ``rows`` (a
    ``vmap`` of :func:`refresh`) given their tables. The due members are taken
    ``group`` at a time, in order, in as many passes as it takes (none when no member
    is due): each pass gathers its members, refreshes them together and writes them
    back, so the work is that of the due members, not of the batch (in a batch whose
    members deform at their own pace, a constant-stress sweep, one or two move on a
    given step), and one refresh of ``group`` members is the only one compiled. A batch
    of at most ``group`` members is refreshed whole, the due members taking their new
    tables.

    Each member refreshes at the steps it would alone, with the same numbers.

    Returns ``(bonds, neighbours, refreshed_at, error_bits (B,))``.
    """
    B = due.shape[0]
    K = max(1, min(int(group), B))
    err0 = jnp.zeros(B, jnp.int32)
    n_due = jnp.sum(due.astype(jnp.int32))

    if B <= K:  # a batch no larger than a group: gathering it would copy it whole
        def every(tables):
            nb, nn, e = refresh_some(jnp.arange(B), *tables[:2])

            def pick(old, new):
                return jnp.where(due.reshape((B,) + (1,) * (old.ndim - 1)), new, old)

            new = jax.tree_util.tree_map(pick, tables, (nb, nn, positions))
            return (*new, jnp.where(due, e, 0).astype(jnp.int32))

        return jax.lax.cond(n_due > 0, every, lambda t: (*t, err0),
                            (bonds, neighbours, refreshed_at))

    rank = jnp.cumsum(due.astype(jnp.int32)) - 1  # a due member's place among the due

    def one_pass(carry):
        bonds, neighbours, refreshed_at, err, done = carry
        this = due & (rank >= done) & (rank < done + K)
        rows = jnp.nonzero(this, size=K, fill_value=B)[0]  # B: no member (dropped)
        at = jnp.minimum(rows, B - 1)
        nb, nn, e = refresh_some(at, jax.tree_util.tree_map(lambda x: x[at], bonds),
                                 jax.tree_util.tree_map(lambda x: x[at], neighbours))

        def put(x, v):
            return x.at[rows].set(v, mode="drop")

        return (jax.tree_util.tree_map(put, bonds, nb),
                jax.tree_util.tree_map(put, neighbours, nn), put(refreshed_at, positions[at]),
                put(err, e.astype(jnp.int32)), done + K)

    out = jax.lax.while_loop(lambda c: c[-1] < n_due, one_pass,
                             (bonds, neighbours, refreshed_at, err0, jnp.int32(0)))
    return out[:-1]


def remove_unit_pair(bonds: BondTable, unit_a, unit_b) -> BondTable:
    """Empty every slot joining units ``unit_a`` and ``unit_b`` (the notch)."""
    ua, ub = bonds.i // N_PERIM, bonds.j // N_PERIM
    cut = ((ua == unit_a) & (ub == unit_b)) | ((ua == unit_b) & (ub == unit_a))
    new, _ = _with_incident(bonds, occupied=bonds.occupied & ~cut,
                            weight=jnp.where(cut, 0.0, bonds.weight), bonded=bonds.bonded & ~cut)
    return new


__all__ = [
    "UNIT_RADIUS",
    "UNIT_SKIN",
    "unit_cutoff",
    "unit_neighbor_fn",
    "table_from_pairs",
    "first_true",
    "refresh",
    "refresh_if_moved",
    "moved_half_skin",
    "refresh_members",
    "remove_unit_pair",
]
