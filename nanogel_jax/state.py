r"""Dynamic state: node positions, the bond-slot table, step counter, key, error code;
batches of realisations (:func:`stack_states`, :func:`member`).

Bonds live in a table of fixed capacity ``C`` (slots), so breaking, forming or
refreshing candidate pairs never changes a shape:

* ``i, j`` -- perimeter indices of the slot's pair (``i < j``; empty slots hold 0, 0);
* ``occupied`` -- the slot holds a pair (a bond, a broken bond or a candidate);
* ``weight`` -- connected weight :math:`w \in [0, 1]` the force code multiplies by
  (the stochastic kinetics keeps it 0 or 1; a relaxed mode may carry probabilities);
* ``labile`` -- bond type (stable bonds exist only from preparation; a bond formed
  during a run is labile);
* ``bonded`` -- the pair has been bonded at some time, so when broken it repels
  (docs/model.md s.1); a candidate that has never bonded exerts no force unless
  excluded volume is on.

For gathers without scatters, every perimeter node also carries its incident list
``incident[m, p]`` (slot indices, ``C`` for an empty entry, of capacity ``M``) with
``incident_sign = +1`` where the node is ``j`` and ``-1`` where it is ``i``, and each
slot knows its position in the lists of its two nodes (``rank_i``, ``rank_j``).
These are derived from ``i, j`` at every candidate refresh.

Without excluded volume only a connected or once-bonded slot exerts a force (about
half of them in a prepared sample), so the step computes the forces over a second,
shorter list of those slots (``incident.force_table``): ``force_slot[F]`` (their slot
indices in ascending order, ``C`` for an empty entry), their nodes ``force_i[F]``,
``force_j[F]`` (0 for an empty entry; kept with the list, so a step does not gather
them from the table), their own incident lists ``force_incident[Mf, Np]``,
``force_sign`` (entries index ``force_slot``; ``F`` for an empty one) and ``listed[C]``,
which slots the list holds. They are derived from the
slots as well: rebuilt at every refresh and whenever a step's bond events change which
slots exert a force (a pair bonding for the first time; a model without reformation
never adds one). A table built without them (``None``) is used whole; a table changed
by hand takes its new list from ``incident.list_forces``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

# Error bits (an int32 bitmask in NetworkState.error).
NONFINITE_POSITIONS = 1
NONFINITE_RATES = 2
SLOT_OVERFLOW = 4
INCIDENT_OVERFLOW = 8
NEIGHBOUR_OVERFLOW = 16
FORCE_LIST_OVERFLOW = 32
OVERFLOW_BITS = SLOT_OVERFLOW | INCIDENT_OVERFLOW | NEIGHBOUR_OVERFLOW | FORCE_LIST_OVERFLOW
# The fields of a BondTable that make up its force list (derived from its slots).
FORCE_LIST_FIELDS = ("listed", "force_slot", "force_i", "force_j", "force_incident",
                     "force_sign")

ERROR_NAMES = {
    NONFINITE_POSITIONS: "node positions became non-finite",
    NONFINITE_RATES: "bond rates/probabilities became non-finite",
    SLOT_OVERFLOW: "bond-slot table overflowed (more candidate pairs than slots)",
    INCIDENT_OVERFLOW: "a node has more bond slots than its incident-list capacity",
    NEIGHBOUR_OVERFLOW: "the unit neighbour list overflowed its capacity",
    FORCE_LIST_OVERFLOW: "more force-exerting slots than the force list holds (in all, "
                         "or at a node)",
}


def describe_error(code: int) -> str:
    """Human-readable list of the bits set in an error ``code``."""
    names = [msg for bit, msg in ERROR_NAMES.items() if code & bit]
    return "; ".join(names) if names else "no error"


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BondTable:
    """Fixed-capacity bond slots and the per-node incident lists (see module docstring).

    Shapes: ``C`` slots, ``Np`` perimeter nodes, ``M`` incident entries per node; ``F``
    entries of the force list and ``Mf`` force entries per node.
    """

    i: Any  # int32[C]
    j: Any  # int32[C]
    occupied: Any  # bool[C]
    weight: Any  # float[C]
    labile: Any  # bool[C]
    bonded: Any  # bool[C]
    incident: Any  # int32[M, Np]
    incident_sign: Any  # float[M, Np]
    rank_i: Any  # int32[C]
    rank_j: Any  # int32[C]
    listed: Any = None  # bool[C]
    force_slot: Any = None  # int32[F]
    force_i: Any = None  # int32[F]
    force_j: Any = None  # int32[F]
    force_incident: Any = None  # int32[Mf, Np]
    force_sign: Any = None  # float[Mf, Np]

    @property
    def capacity(self) -> int:
        return self.i.shape[-1]

    @property
    def incident_capacity(self) -> int:
        return self.incident.shape[-2]

    @property
    def force_capacity(self) -> int | None:
        """``F``, the entries of the force list (``None``: the table has none)."""
        return None if self.force_slot is None else self.force_slot.shape[-1]

    @property
    def force_incident_capacity(self) -> int | None:
        """``Mf``, the force-list entries per node (``None``: the table has none)."""
        return None if self.force_incident is None else self.force_incident.shape[-2]

    def connected(self):
        return self.occupied & (self.weight > 0.5)

    def replace(self, **changes: Any) -> BondTable:
        return dataclasses.replace(self, **changes)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class NetworkState:
    """Everything that changes during a run (a pytree; vmap adds a leading batch axis).

    Attributes:
        positions: ``(n_units, 7, 2)`` node positions.
        reference: ``(n_units, 7, 2)`` positions at step 0 of the current phase
            (clamped nodes are placed from it and the step counter).
        bonds: the :class:`BondTable`.
        neighbours: unit neighbour list (jax-md ``NeighborList``) used to refresh
            candidate pairs.
        refreshed_at: ``(n_units, 7, 2)`` node positions at the last candidate refresh
            (the displacement trigger of ``candidates.refresh_if_moved``).
        notch: ``(2,)`` int32 units whose bonds are removed and may not reform
            (``-1, -1`` for no notch).
        step: int32 step counter of the current phase; time is ``step * dt``.
        key: PRNG key of the realisation; step ``n`` draws from ``fold_in(key, n)``.
        error: int32 bitmask (see ``ERROR_NAMES``); the state freezes once it is set.
        error_step: step at which the first error occurred (-1 if none).
        stopped: the run's stop condition (e.g. fracture) has held; the state freezes.
        stop_step: step at which the stop condition was first seen (-1 if never).
        position_residual: ``(n_units, 7, 2)`` what the float32 sums of the position
            updates dropped, carried into the next step's update (compensated
            summation, ``integrators/summation.py``): the position is
            ``positions + position_residual``, the forces see ``positions``. Zero in
            float64, whose updates need no compensation.
    """

    positions: Any
    reference: Any
    bonds: BondTable
    neighbours: Any
    refreshed_at: Any
    notch: Any
    step: Any
    key: Any
    error: Any
    error_step: Any
    stopped: Any
    stop_step: Any
    position_residual: Any

    def replace(self, **changes: Any) -> NetworkState:
        return dataclasses.replace(self, **changes)


def bond_counts(bonds: BondTable) -> dict[str, Any]:
    """Connected bonds in total, stable and labile (works on batched tables)."""
    conn = bonds.connected()
    n_labile = jnp.sum(conn & bonds.labile, axis=-1)
    n_total = jnp.sum(conn, axis=-1)
    return {"total": n_total, "stable": n_total - n_labile, "labile": n_labile}


def to_numpy(tree: Any) -> Any:
    """Copy a pytree of device arrays to numpy."""
    return jax.tree_util.tree_map(np.asarray, tree)


def stack_states(states: list[NetworkState]) -> NetworkState:
    """Stack realisations along a new leading (batch) axis.

    ``ValueError`` before anything is traced for an empty list, or when a state differs
    from the first in a field's shape or dtype (another sample or capacity, another
    precision, or an already batched state), naming the field and the realisation.
    """
    states = list(states)
    if not states:
        raise ValueError("stack_states needs at least one state, got an empty list")
    def fields(state):
        return {jax.tree_util.keystr(path): x
                for path, x in jax.tree_util.tree_flatten_with_path(state)[0]}

    first = fields(states[0])
    for k, state in enumerate(states):
        if k and type(state) is not type(states[0]):
            raise ValueError(f"stack_states: state {k} is not a {type(states[0]).__name__} "
                             f"like state 0 (got {type(state).__name__})")
        if isinstance(state, NetworkState) and jnp.ndim(state.step) != 0:
            raise ValueError(f"stack_states: state {k} is already a batch (its step has "
                             f"shape {tuple(jnp.shape(state.step))}): stack each state "
                             "unbatched (init_state of the same model)")
        if not k:
            continue
        leaves = fields(state)
        for name in [*first, *(n for n in leaves if n not in first)]:
            a, b = first.get(name), leaves.get(name)
            sa, sb = (None if x is None else tuple(jnp.shape(x)) for x in (a, b))
            da, db = (None if x is None else jnp.result_type(x) for x in (a, b))
            if sa != sb or da != db:
                raise ValueError(
                    f"stack_states: field {name} of state {k} is {db}{list(sb or ())}, of "
                    f"state 0 {da}{list(sa or ())}: the realisations of one batch need one "
                    "model (sample, capacities) and one precision, each state unbatched "
                    "(init_state of the same model)")
    # stacked on the host: exact, and nothing to compile per leaf and batch size
    return jax.tree_util.tree_map(
        lambda *x: jnp.asarray(np.stack([np.asarray(a) for a in x])), *states)


def member(states: NetworkState, b: int) -> NetworkState:
    """Realisation ``b`` of a batch (the inverse of :func:`stack_states`), as host
    (numpy) arrays: to draw it, save it, or write it to a trajectory."""
    if jnp.ndim(states.step) != 1:
        raise ValueError(f"member takes one realisation out of a batch; this state's step "
                         f"has shape {tuple(jnp.shape(states.step))}")
    n = int(jnp.shape(states.step)[0])
    if not -n <= b < n:
        raise ValueError(f"member {b} of a batch of {n} realisations")
    return jax.tree_util.tree_map(lambda x: np.asarray(x[b]), states)
