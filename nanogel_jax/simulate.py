r"""The run driver: chunks, recorders every k steps, errors and overflow.

:func:`run` advances one realisation, or a batch of them (states stacked along a
leading axis, ``vmap`` inside the compiled call), by ``n_steps`` steps. It records the
chosen observables every ``record_every`` steps without keeping every step in
memory, runs in host chunks of ``chunk_steps`` (for progress and bounded device
memory; each chunk is the scan core :func:`nanogel_jax.driver.scan_blocks` over the
model's step), and turns error bits into exceptions at the chunk boundary:

* an overflow of a fixed capacity (bond slots, incident lists, unit neighbours) grows
  that capacity on the host and reruns the chunk from its start (jax-md's
  ``allocate`` cannot run under ``jit``/``vmap``: jax-md issues 101, 192);
* non-finite positions or rates raise :class:`NonFiniteError` naming the quantity, the
  step and the realisation (``throw=False``: that realisation freezes at its last good
  step, a :class:`NonFiniteWarning` says so, and the others go on). Nothing returns
  NaNs silently.

Optionally the connected state of every slot after every step is recorded
(``record_events``) and can be replayed (``replay_events``): the replayed run makes no
random draws, so its continuous dynamics can be differentiated or finite-differenced.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections import Counter
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import cache, interrupts, memory, stability
from . import observables as observables_lib
from .bond_updates import refreshes
from .capacity import capacities, grow
from .distributed import BATCH_MESH_AXIS, shard_batch, sharding_for
from .driver import scan_blocks
from .errors import (
    CapacityError,
    CapacityWarning,
    CutOffWarning,
    NonFiniteError,
    NonFiniteWarning,
)
from .model import Model
from .params import Params, validate
from .state import (
    OVERFLOW_BITS,
    SLOT_OVERFLOW,
    NetworkState,
    describe_error,
)
from .step import make_batch_refresh, make_step

# Name of the realisation axis of a batched run (collectives over it: step.make_step).
BATCH_AXIS = "realisation"

_TRACES: Counter = Counter()


def trace_count() -> int:
    """How many times a chunk function has been traced (compiled) in this process."""
    return sum(_TRACES.values())


@dataclasses.dataclass
class Trajectory:
    """What a run recorded.

    Attributes:
        records: observable name -> array ``(n_records, ...)``, or ``(batch, n_records,
            ...)`` for a batch; record ``k`` is taken after step ``(k + 1) * record_every``
            of the run.
        events: connected state of every slot after every step, ``(n_steps, C)`` (batched:
            ``(batch, n_steps, C)``), if recorded.
        record_every: steps between records.
    """

    records: dict[str, np.ndarray]
    events: np.ndarray | None
    record_every: int


def _params_axes(params: Params):
    return jax.tree_util.tree_map(lambda x: 0 if jnp.ndim(x) > 0 else None, params)


def batch_mesh(state: NetworkState) -> Mesh | None:
    """The device mesh a batched state is laid over (``distributed.shard_batch``), if any."""
    sharding = getattr(state.positions, "sharding", None)
    if (isinstance(sharding, NamedSharding) and sharding.mesh.size > 1
            and tuple(sharding.spec)[:1] == (BATCH_MESH_AXIS,)):
        return sharding.mesh
    return None


def spread(state: NetworkState, params: Params) -> tuple[NetworkState, Params]:
    """A batch not yet laid over devices, laid over the most local devices that divide it
    (``distributed.sharding_for``; each member's numbers are unchanged), and the
    parameters laid over the devices of the batch: a batch that comes back laid out
    from one chunk meets its next chunk's parameters, fresh from the host, on the same
    devices, so every chunk calls the one program compiled for the first. Anything
    else as it is."""
    if np.ndim(state.step) != 1:
        return state, params
    mesh = batch_mesh(state)
    if mesh is not None:
        return state, shard_batch(params, NamedSharding(mesh, PartitionSpec(BATCH_MESH_AXIS)))
    sharding = sharding_for(int(np.shape(state.step)[0]))
    if sharding is None:
        return state, params
    return shard_batch(state, sharding), shard_batch(params, sharding)


def _chunk_fn(model: Model, n_steps: int, record_every: int, names: tuple[str, ...],
              record_events: bool, replay: bool, batched: bool, params_axes, stop: str | None,
              mesh: Mesh | None = None):
    """The compiled chunk of a run with these arguments, built once per model value."""
    key = (n_steps, record_every, names, record_events, replay, batched, stop, mesh,
           jax.tree_util.tree_structure(params_axes), tuple(jax.tree_util.tree_leaves(
               params_axes, is_leaf=lambda x: x is None)))
    return cache.cached(model, "simulate.chunk", key, lambda: _build_chunk_fn(
        model, n_steps, record_every, names, record_events, replay, batched, params_axes,
        stop, mesh))


def _build_chunk_fn(model, n_steps, record_every, names, record_events, replay, batched,
                    params_axes, stop, mesh):
    # A batch refreshes only its members that moved, before the vmap of the rest of the
    # step (step.make_batch_refresh); one realisation refreshes inside its step.
    bond_update = "replay" if replay else "stochastic"
    batch_refresh = batched and refreshes(model, bond_update)
    step = make_step(model, bond_update, batch_axis=BATCH_AXIS if batched else None,
                     refresh=not batch_refresh)
    obs = observables_lib.get(names)
    stop_fn = observables_lib.get((stop,))[stop] if stop else None
    n_records = n_steps // record_every

    def observe_one(st, params):
        return {n: f(model, st, params) for n, f in obs.items()}

    def check_one(st, params):
        """The stop check of one realisation after a block of steps, and its records."""
        if stop_fn is not None:
            hit = stop_fn(model, st, params) & ~st.stopped
            st = st.replace(stopped=st.stopped | hit,
                            stop_step=jnp.where(hit, st.step, st.stop_step))
        return st, observe_one(st, params)

    advance_one, observe, check_and_observe = step, observe_one, check_one
    if batched:
        observe = jax.vmap(observe_one, in_axes=(0, params_axes))
        check_and_observe = jax.vmap(check_one, in_axes=(0, params_axes))
        member_step = jax.vmap(step, in_axes=(0, params_axes, None, 0 if replay else None)
                               + ((0,) if batch_refresh else ()), axis_name=BATCH_AXIS)
        advance_one = member_step
        if batch_refresh:
            refresh = make_batch_refresh(model, params_axes)

            def advance_one(st, params, now, w):
                st, err = refresh(st, params, now)
                return member_step(st, params, now, w, err)

    def chunk(state, params, start, events):
        _TRACES[id(model)] += 1

        def advance(st, xs):
            g, w = xs
            st, _ = advance_one(st, params, g % model.refresh_every == 0, w)
            return st, (st.bonds.connected() if record_events else None)

        skip = None
        if stop_fn is not None:  # every member has stopped: no more steps in this chunk
            skip = (lambda st: jnp.all(st.stopped), lambda st: (st, observe(st, params)))
        g = start + jnp.arange(n_steps, dtype=jnp.int32)
        # the recorded weights (..., n_steps, C) are scanned over their steps
        w = None if events is None else jnp.moveaxis(events, -2, 0)
        state, recs, ev = scan_blocks(advance, lambda st: check_and_observe(st, params),
                                      state, (g, w), n_records, record_every, skip=skip)
        if batched:  # records (n_records, B, ...) -> (B, n_records, ...)
            recs = jax.tree_util.tree_map(lambda x: jnp.moveaxis(x, 0, 1), recs)
        if ev is not None:  # (n_steps, ..., C) -> (..., n_steps, C)
            ev = jnp.moveaxis(ev, 0, -2)
        return state, recs, ev

    if mesh is not None:
        # Each device runs its own members (vmap inside, no cross-device gathers; the
        # batch votes of make_step are then per device, as for an unsharded batch of
        # that device's members).
        rows = PartitionSpec(BATCH_MESH_AXIS)
        p_specs = jax.tree_util.tree_map(lambda a: PartitionSpec() if a is None else rows,
                                         params_axes, is_leaf=lambda x: x is None)
        chunk = jax.shard_map(chunk, mesh=mesh, in_specs=(rows, p_specs, PartitionSpec(),
                                                          rows if replay else None),
                              out_specs=rows, check_vma=False)
    return jax.jit(chunk)


def _diverging_dt(model: Model, params: Params) -> str | None:
    """Why a run whose capacity overflowed diverges, if its ``dt`` is at or beyond the
    integrator's stability limit (``stability``); ``None`` otherwise or when traced."""
    values = (params.dt, params.kappa, params.mobility)
    if any(isinstance(x, jax.core.Tracer) for x in values):
        return None
    try:
        stability.check_dt(model.integrator, *values)
    except ValueError as exc:
        return (f"{exc}, and more capacity cannot help a diverging run (the nodes fly "
                "apart and meet ever more candidates): reduce dt")
    return None


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_state(model: Model, state: NetworkState) -> None:
    """Raise ``ValueError`` if ``state`` does not fit ``model`` (shapes, dtype)."""
    if not isinstance(state, NetworkState):
        raise TypeError(f"state must be a NetworkState, got {type(state).__name__}")
    expected = (model.topology.n_units, 7, 2)
    shape = tuple(np.shape(state.positions))
    if shape[-3:] != expected or len(shape) not in (3, 4):
        raise ValueError(
            f"state.positions must have shape {expected} (or (batch, *{expected})) for a "
            f"{model.topology.rows}x{model.topology.cols} sample, got {shape}"
        )


def _check_cut_off(model: Model, params: Params) -> None:
    """Warn when the traced cut-off ``params.r_cut`` reaches beyond the pairs the static
    model lists (``model.r_keep`` = its topology's r_cut + skin): pairs in between feel
    forces and break but can never become candidates, so they never form. (Without
    formation, ``kinetics`` or ``reform`` off, the two may differ freely.)"""
    if not (model.kinetics and model.reform):
        return
    r_cut = float(np.max(np.asarray(params.r_cut)))
    if r_cut > model.r_keep + 1e-12:
        warnings.warn(f"params.r_cut = {r_cut:g} reaches beyond the pairs this model lists "
                      f"(its cut-off {model.topology.r_cut:g} + skin {model.skin:g} = "
                      f"{model.r_keep:g}): pairs farther apart than {model.r_keep:g} never "
                      "form; make the model with make_model(..., r_cut=params.r_cut) for "
                      "one cut-off (the command line sets both)", CutOffWarning, stacklevel=3)


def run(
    model: Model,
    state: NetworkState,
    params: Params,
    n_steps: int,
    *,
    record_every: int | None = None,
    observables: tuple[str, ...] = (),
    record_events: bool = False,
    replay_events: np.ndarray | None = None,
    chunk_steps: int | None = None,
    progress: bool | Any = False,
    stop: str | None = None,
    max_grow: int = 6,
    throw: bool = True,
) -> tuple[NetworkState, Trajectory]:
    """Advance ``state`` by ``n_steps`` steps of ``model`` with ``params``.

    Args:
        model: the static model.
        state: one realisation, or a batch stacked along a leading axis. A batch is
            run over the local devices (:func:`spread`): with several, as on the command
            line's CPU layout (:mod:`nanogel_jax.cores`), each runs its share of the
            members.
        params: traced parameters; a leaf with a leading batch axis is swept per member.
        n_steps: steps to take (a multiple of ``record_every``).
        record_every: steps between records (default ``n_steps``: one record at the end).
        observables: names from :data:`nanogel_jax.observables.OBSERVABLES`.
        record_events: also return the connected state of every slot after every step.
        replay_events: events of an earlier run to replay instead of the kinetics.
        chunk_steps: steps per compiled call (default: all; a multiple of ``record_every``).
        progress: show a tqdm progress bar over chunks (or pass a tqdm instance).
        stop: name of a boolean observable (e.g. ``"fractured"``) checked every
            ``record_every`` steps; a realisation for which it holds freezes
            (``state.stopped``, ``state.stop_step``), a chunk whose members have all
            stopped skips its remaining steps, and the run returns early when all have
            stopped (the records then end there).
        max_grow: how many capacity growths to allow before giving up.
        throw: raise :class:`NonFiniteError` at the end of the chunk in which a
            realisation's positions or rates went non-finite (default). ``False``: that
            realisation freezes at its last good step and the others go on; its result
            code is ``state.error`` (bits, ``describe_error``) with ``state.error_step``
            the step that failed, and a :class:`NonFiniteWarning` says so. A run whose
            members have all failed (or stopped) returns early.

    Returns:
        ``(state, trajectory)``.
    """
    check_state(model, state)
    validate(params, batch=int(np.shape(state.step)[0]) if np.ndim(state.step) == 1 else None)
    _check_cut_off(model, params)
    state_bytes = sum(math.prod(np.shape(x)) * np.dtype(x.dtype).itemsize
                      for x in jax.tree_util.tree_leaves(state))
    memory.check_fits(f"a compiled run of this state ({state_bytes / 2**20:.3g} MiB; "
                      f"{memory.COMPILED_PER_STATE:g} times that while it runs)",
                      memory.run_bytes(state_bytes))
    n_steps = _check_int("n_steps", n_steps, 1)
    record_every = n_steps if record_every is None else _check_int("record_every", record_every, 1)
    if n_steps % record_every:
        raise ValueError(f"n_steps ({n_steps}) must be a multiple of record_every ({record_every})")
    chunk_steps = n_steps if chunk_steps is None else _check_int("chunk_steps", chunk_steps, 1)
    chunk_steps = min(chunk_steps, n_steps)
    if chunk_steps % record_every:
        raise ValueError(
            f"chunk_steps ({chunk_steps}) must be a multiple of record_every ({record_every})"
        )
    names = tuple(observables)
    observables_lib.get(names + ((stop,) if stop else ()))
    batched = np.ndim(state.step) == 1
    replay = replay_events is not None
    if replay:
        replay_events = np.asarray(replay_events, bool)
        want = (n_steps,) if not batched else (np.shape(state.step)[0], n_steps)
        if replay_events.shape[:-1] != want:
            raise ValueError(f"replay_events must have shape {want + ('C',)}, got "
                             f"{replay_events.shape}")
        while replay_events.shape[-1] > state.bonds.capacity:
            state = grow(model, state, SLOT_OVERFLOW)
    axes = _params_axes(params)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = progress if not isinstance(progress, bool) else tqdm(total=n_steps, unit="step")
    recs_all: list[dict] = []
    events_all: list[np.ndarray] = []
    done, grows = 0, 0
    start0 = int(np.max(np.asarray(state.step)))
    # members frozen by an error (with throw, a state that comes in failed raises too)
    failed = np.zeros(np.size(state.step), bool)
    if not throw:
        failed = np.asarray(state.error).reshape(-1) != 0
    while done < n_steps:
        interrupts.raise_pending()  # a Ctrl-C that Python swallowed stops here
        n = min(chunk_steps, n_steps - done)
        state, params = spread(state, params)  # again after a growth
        fn = _chunk_fn(model, n, record_every, names, record_events, replay, batched, axes, stop,
                       batch_mesh(state) if batched else None)
        ev_in = None
        if replay:
            ev_in = jnp.asarray(replay_events[..., done:done + n, :state.bonds.capacity])
        new, recs, ev = fn(state, params, jnp.int32(start0 + done), ev_in)
        error = np.asarray(new.error)
        codes = np.bitwise_or.reduce(error.ravel()) if error.size else 0
        if codes & OVERFLOW_BITS:
            over = np.flatnonzero((error.reshape(-1) & OVERFLOW_BITS) != 0)
            steps = np.asarray(new.error_step).reshape(-1)[over]
            where = (f"{describe_error(int(codes & OVERFLOW_BITS))} in realisation(s) "
                     f"{over.tolist()} at step(s) {steps.tolist()}")
            diverging = _diverging_dt(model, params)
            if diverging:
                raise CapacityError(f"{where}: {diverging}")
            if grows >= max_grow:
                raise CapacityError(
                    f"{where}, still after {grows} growths to (slots, incident, neighbours) "
                    f"= {capacities(state)}: a cut-off r_cut + skin = "
                    f"{float(np.max(params.r_cut)) + model.skin:g} far above the default "
                    f"2.2 lists many candidate pairs per node, or the sample is being "
                    f"crushed together; pass max_grow to allow more growths")
            old = capacities(state)
            state = grow(model, state, int(codes & OVERFLOW_BITS))
            warnings.warn(f"{where}: grew (slots, incident, neighbours) from {old} to "
                          f"{capacities(state)} and reran the chunk", CapacityWarning,
                          stacklevel=2)
            grows += 1
            continue
        fresh = (error.reshape(-1) != 0) & ~failed
        for where in np.flatnonzero(fresh):
            step_at = int(np.asarray(new.error_step).reshape(-1)[where])
            member = f" in realisation {where} of the batch" if batched else ""
            message = (f"{describe_error(int(error.reshape(-1)[where]))} at step "
                       f"{step_at}{member} (dt = {params.dt}); reduce dt or check the "
                       "parameters")
            if throw:
                raise NonFiniteError(message)
            warnings.warn(f"{message}; it froze at its last good step (state.error, "
                          "state.error_step) and the others went on", NonFiniteWarning,
                          stacklevel=2)
        failed |= fresh
        state = new
        recs_all.append(jax.tree_util.tree_map(np.asarray, recs))
        if record_events:
            events_all.append(np.asarray(ev))
        done += n
        if bar is not None:
            bar.update(n)
        over = np.asarray(state.stopped).reshape(-1) | failed
        if (stop is not None or failed.any()) and bool(np.all(over)):
            if bar is not None:  # the steps every member skips count as done
                bar.update(n_steps - done)
            break
    if bar is not None and isinstance(progress, bool):
        bar.close()
    axis = 1 if batched else 0
    records = {k: np.concatenate([r[k] for r in recs_all], axis=axis) for k in names}
    events = None
    if record_events:
        C = state.bonds.capacity
        padded = [np.pad(e, [(0, 0)] * (e.ndim - 1) + [(0, C - e.shape[-1])]) for e in events_all]
        events = np.concatenate(padded, axis=axis)
    return state, Trajectory(records=records, events=events, record_every=record_every)

