r"""A pure rollout of the network dynamics: one traced function, jit-, grad- and vmap-able.

:func:`nanogel_jax.run` is a host loop (chunks, capacity growth, exceptions) and is not
differentiable. :func:`rollout` scans a one-step function over ``n_steps`` steps inside
one trace (the scan core of :mod:`nanogel_jax.driver`, checkpointed) and records
observables every ``record_every`` steps, so ``jax.grad``, ``jax.jvp`` and ``jax.vmap``
reach through the whole run.

Step protocol, that of :func:`nanogel_jax.make_step`: ``step(state, params, refresh_now,
x) -> (state, log_prob)``, where ``x`` is this step's slice of ``xs`` (e.g. replayed bond
weights, or ``None``) and ``log_prob`` the log-probability of the bond events the step
drew (0 for a step that draws none). The rollout also records the running sum of
``log_prob``.

Memory of reverse mode: ``checkpoint_every`` (:mod:`nanogel_jax.driver`; measured
figures in ``docs/gradients.md``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax.numpy as jnp

from .. import observables as observables_lib
from ..driver import check_schedule, scan_blocks
from ..model import Model
from ..params import Params
from ..state import NetworkState


def resolve_observables(observables) -> dict[str, Callable]:
    """Observable functions from names of the registry or a ``{name: fn}`` mapping."""
    if isinstance(observables, dict):
        return dict(observables)
    return observables_lib.get(tuple(observables))


def rollout(
    model: Model,
    step: Callable,
    state: NetworkState,
    params: Params,
    n_steps: int,
    *,
    record_every: int | None = None,
    observables=(),
    xs: Any = None,
    start: Any = None,
    checkpoint_every: int | str | None = "auto",
):
    """Scan ``step`` over ``n_steps`` steps of one realisation; a pure function.

    Args:
        model: the static model (observables read its topology).
        step: one-step function of the protocol in the module docstring.
        state: one realisation.
        params: traced parameters.
        n_steps: steps to take (a multiple of ``record_every``).
        record_every: steps between records (default ``n_steps``: one record at the end).
        observables: registry names or a ``{name: fn(model, state, params)}`` mapping.
        xs: per-step inputs with leading axis ``n_steps`` (e.g. replayed weights), or None.
        start: global index of the first step (default ``state.step``); step ``g``
            checks the candidate refresh trigger when ``g % model.refresh_every == 0``,
            as in :func:`nanogel_jax.run`. Pass it unbatched under ``vmap``, and build
            the step with the ``vmap``'s ``batch_axis``, so that the refresh stays a
            real branch.
        checkpoint_every: ``"auto"`` (segments near sqrt(n_steps)), an int, or None (no
            checkpointing; memory grows with ``n_steps``).

    Returns:
        ``(state, records)``: ``records[name]`` has shape ``(n_records, ...)``, and
        ``records["log_prob"]`` is the running sum of the steps' event log-probabilities.
    """
    record_every, checkpoint_every = check_schedule(n_steps, record_every, checkpoint_every)
    obs = resolve_observables(observables)
    start = state.step if start is None else start
    g = jnp.asarray(start, jnp.int32) + jnp.arange(n_steps, dtype=jnp.int32)

    def advance(carry, gx):
        st, lp = carry
        gi, x = gx
        st, dlp = step(st, params, gi % model.refresh_every == 0, x)
        return (st, lp + dlp), None

    def finish(carry):
        st, lp = carry
        recs = {name: fn(model, st, params) for name, fn in obs.items()}
        recs["log_prob"] = lp
        return carry, recs

    lp0 = jnp.zeros((), state.positions.dtype)
    (state, _), records, _ = scan_blocks(advance, finish, (state, lp0), (g, xs),
                                         n_steps // record_every, record_every,
                                         checkpoint_every=checkpoint_every)
    return state, records
