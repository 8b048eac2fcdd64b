r"""The one-step function of a model, :func:`make_step`, and the refresh of a batch,
:func:`make_batch_refresh`.

One step of length :math:`\Delta t` (``make_step``):

1. refresh the candidate pairs once a node has moved more than skin/2 since the last
   refresh (the Verlet criterion, checked every ``refresh_every`` steps;
   ``candidates.refresh_if_moved``; a batch refreshes only its members that moved,
   before the ``vmap`` of the rest of the step: :func:`make_batch_refresh`);
2. Bell kinetics on the positions at the start of the step, with draws
   ``uniform(fold_in(key, step))`` (``kinetics.kinetics_step``), or another kinetics
   strategy of :mod:`nanogel_jax.bond_updates` (replayed, relaxed or scored events);
3. integrate the overdamped motion :math:`\dot x_i = \mu (F_i + F_i^{ext})` with the
   bonds of step 2 held fixed (RK4 by default; the integrator's ``init`` evaluates the
   first stage with the slot geometry of step 2), the forces summed over the slots that
   exert one (the force list, rebuilt when step 2 bonded a pair for the first time:
   ``incident.relist_if_changed``; the same forces, but for the last bit where
   XLA fuses a multiply-add differently) by an integrator of two stages or more; with
   one force evaluation (Euler) gathering the list costs more than it saves, and the
   forces are summed over the whole table (``benchmarks/NOTES.md``); in float32 the
   step's increment is added to the positions with compensated summation
   (``integrators/summation.py``: the rounding of each sum is carried in
   ``position_residual`` into the next, so a slow pull's updates of a few units in the
   last place add up);
4. place clamped nodes from the step counter, :math:`x_0 + v\,(n+1)\Delta t`
   (never accumulated);
5. check for non-finite positions; a step that sets an error bit commits nothing but
   the bit: the state freezes at its last good step and ``error_step`` keeps the step
   that failed (a state whose stop condition has held, ``stopped``, freezes too).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import bond_updates, candidates, incident, integrators, potentials
from .integrators import summation
from .model import Model
from .params import Params
from .state import NONFINITE_POSITIONS, BondTable, NetworkState


def make_step(model: Model, bond_update: str = "stochastic", batch_axis: str | None = None,
              refresh: bool = True, positions_gradient: bool = True):
    """Build ``step(state, params, refresh_now[, x]) -> (state, log_prob)`` for one
    realisation.

    ``bond_update`` is the kinetics strategy of step 2 (:mod:`nanogel_jax.bond_updates`):
    ``"stochastic"`` (drawn Bell kinetics, as ``ng.run``), ``"replay"`` (the recorded
    connected weights ``x`` of this step, no draws), ``"relaxed"`` (mean-field
    weights) or ``"score"`` (the stochastic events and their log-probability;
    ``positions_gradient`` as there). ``log_prob`` is the log-probability of the events
    the step drew: 0 unless ``"score"``, and 0 for a frozen or failing step.

    ``refresh_now`` is a scalar bool shared by the whole batch (so ``lax.cond`` stays a
    real branch under ``vmap``). ``batch_axis`` names the ``vmap`` axis the step will
    run under (``None`` for one realisation), so that branches on rare events are taken
    for the batch as a whole. ``refresh=False`` leaves step 1 out, for a batch whose
    refresh runs before the step (:func:`make_batch_refresh`, whose error bits the step
    takes as ``refresh_error``).
    """
    integrator = integrators.get(model.integrator)
    update = bond_updates.make_bond_update(model, bond_update, batch_axis, positions_gradient)
    forming = bond_updates.refreshes(model, bond_update)  # new pairs may bond
    listed = not model.excluded_volume and integrator.STAGES > 1  # forces over the list
    refreshing = forming and refresh

    def step(state: NetworkState, params: Params, refresh_now, x=None, refresh_error=None):
        # A stopped or failed realisation keeps its state (it "freezes").
        frozen = (state.error != 0) | state.stopped
        bonds, neighbours, refreshed_at = state.bonds, state.neighbours, state.refreshed_at
        err = jnp.int32(0) if refresh_error is None else refresh_error
        if refreshing:
            bonds, neighbours, refreshed_at, err = candidates.refresh_if_moved(
                bonds, neighbours, refreshed_at, state.positions, state.notch,
                params.r_cut + model.skin, model.skin, refresh_now, batch_axis, frozen,
                model.new_pair_labile(state.key, params, state.positions.dtype))
        # shared by the kinetics and the integrator's first stage
        geometry = potentials.slot_components(state.positions, bonds)
        bonds, kerr, log_prob = update(state, bonds, geometry[2], params, x)
        relisted = False
        if forming:  # only a pair bonding for the first time adds to the force list
            bonds, ferr, relisted = incident.relist_if_changed(bonds, batch_axis)
            kerr = kerr | ferr
        err = err | kerr
        t = state.step.astype(state.positions.dtype) * params.dt
        forcing, geometry = _forcing(bonds, geometry, listed)
        args = (forcing, params)
        first = integrator.init(functools.partial(model.vector_field, geometry=geometry), t,
                                state.positions, args)
        increment = integrator.increment(model.vector_field, t, state.positions, args,
                                         params.dt, first)
        residual = state.position_residual
        if jnp.finfo(state.positions.dtype).bits < 64:  # float32: a slow pull's updates
            positions, residual = summation.compensated_advance(  # are near its spacing
                state.positions, residual, increment)
        else:
            positions = summation.advance(state.positions, increment)
        positions = model.clamp(positions, state.reference, state.step + 1, params)
        err = err | jnp.where(jnp.all(jnp.isfinite(positions)), 0, NONFINITE_POSITIONS)

        # Only the leaves a step changes are selected (the refresh froze its own). A step
        # that sets an error bit commits only the bit: the state stays at its last good
        # step, and error_step is the step that failed.
        held = frozen | (err != 0)

        def keep(old, nw):
            return jnp.where(held, old, nw)

        bonds = bonds.replace(weight=keep(state.bonds.weight, bonds.weight),
                              bonded=keep(state.bonds.bonded, bonds.bonded))
        if forming and bonds.force_slot is not None:  # a rebuilt list is kept with its step
            bonds = incident.relist_held(bonds, relisted, held, batch_axis)
        return state.replace(
            positions=keep(state.positions, positions),
            position_residual=keep(state.position_residual, residual),
            bonds=bonds, neighbours=neighbours,
            refreshed_at=refreshed_at, step=keep(state.step, state.step + 1),
            error=jnp.where(frozen, state.error, err.astype(jnp.int32)),
            error_step=jnp.where(frozen | (err == 0), state.error_step, state.step),
        ), jnp.where(held, 0, log_prob).astype(state.positions.dtype)

    return step


def _forcing(bonds: BondTable, geometry, listed: bool):
    """The table the motion's forces are summed over, and its slot geometry taken from
    ``geometry`` (that of ``bonds``): the force list (``incident.force_table``) where
    ``listed``, else the whole table (with excluded volume every occupied slot exerts a
    force; with one force evaluation per step the list does not pay)."""
    if not listed or bonds.force_slot is None:
        return bonds, geometry
    s = bonds.force_slot
    return incident.force_table(bonds), tuple(potentials.take_padded(g, s) for g in geometry)


# Members of a batch refreshed together by make_batch_refresh (see there): one at a
# time, since a refresh under vmap costs per member what it costs alone (a batch of 32
# 12x15 realisations, every member due: about 2 ms a member in groups of 1, 2, 4 or 8),
# so a larger group only pays for members that are not due.
REFRESH_GROUP = 1


def make_batch_refresh(model: Model, params_axes, group: int = REFRESH_GROUP):
    """Build ``refresh(states, params, refresh_now) -> (states, error_bits)``: step 1 of
    :func:`make_step` for a batch, run before the batch's ``vmap`` of the rest of the
    step (``make_step(..., refresh=False)``, which takes the error bits as its
    ``refresh_error``).

    Only the members that have moved more than skin/2 since their last refresh (and are
    not frozen) are refreshed, each as :func:`make_step` would refresh it alone,
    ``group`` of them at a time gathered into a batch of their own, in as many passes as
    it takes (``candidates.refresh_members``). ``params_axes``: ``0`` for the fields of
    ``params`` given per member, ``None`` for the shared ones (as ``vmap``'s
    ``in_axes``).
    """

    def refresh_one(bonds, neighbours, positions, notch, key, params):
        return candidates.refresh(bonds, neighbours, positions, notch,
                                  params.r_cut + model.skin,
                                  model.new_pair_labile(key, params, positions.dtype))

    refresh_vmapped = jax.vmap(refresh_one, in_axes=(0, 0, 0, 0, 0, params_axes))

    def refresh(states: NetworkState, params: Params, refresh_now):
        frozen = (states.error != 0) | states.stopped
        due = refresh_now & ~frozen & candidates.moved_half_skin(
            states.positions, states.refreshed_at, model.skin)

        def refresh_some(rows, bonds, neighbours):
            # One member runs outside vmap, so that the branches inside its refresh (the
            # unit neighbour list's rebuild, candidates.unit_neighbor_fn) stay branches,
            # not selects of both sides.
            one = rows.shape[0] == 1
            at = rows[0] if one else rows
            p = jax.tree_util.tree_map(lambda x, a: x if a is None else x[at], params,
                                       params_axes, is_leaf=lambda x: x is None)
            own = (states.positions[at], states.notch[at], states.key[at], p)
            if not one:
                return refresh_vmapped(bonds, neighbours, *own)
            first = functools.partial(jax.tree_util.tree_map, lambda x: x[0])
            out = refresh_one(first(bonds), first(neighbours), *own)
            return jax.tree_util.tree_map(lambda x: x[None], out)

        bonds, neighbours, refreshed_at, err = candidates.refresh_members(
            states.bonds, states.neighbours, states.refreshed_at, states.positions, due,
            refresh_some, group)
        return states.replace(bonds=bonds, neighbours=neighbours,
                              refreshed_at=refreshed_at), err

    return refresh
