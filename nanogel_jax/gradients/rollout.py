r"""A pure rollout of the network dynamics: one traced function, jit-, grad- and vmap-able.

:func:`nanogel_jax.run` is a host loop (chunks, capacity growth, exceptions) and is not
differentiable. :func:`rollout` scans a one-step function over ``n_steps`` steps inside
one trace and records observables every ``record_every`` steps, so ``jax.grad``,
``jax.jvp`` and ``jax.vmap`` reach through the whole run.

Step protocol: ``step(state, params, refresh_now, x) -> (state, log_prob)``, where ``x``
is this step's slice of ``xs`` (e.g. replayed bond weights, or ``None``) and
``log_prob`` the log-probability of the bond events the step drew (0 for a step that
draws none). The rollout also records the running sum of ``log_prob``.

Memory of reverse mode. A plain ``lax.scan`` keeps the residuals of every step for the
backward pass, so memory grows linearly with ``n_steps``. With ``checkpoint_every = S``
the scan runs in segments of ``S`` steps, each under ``jax.checkpoint``: the backward
pass stores only the carry at each segment start and recomputes one segment at a time,

.. math:: \text{memory} \approx \frac{N}{S}\,|\text{state}| + S\,|\text{residuals of a step}|,

smallest near :math:`S \sim \sqrt{N}` (``"auto"``), at the price of one more forward
pass. Measured figures are in ``docs/gradients.md`` (``benchmarks/grad_memory.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from .. import observables as observables_lib
from ..model import Model
from ..params import Params
from ..state import NetworkState


def divisors(n: int) -> list[int]:
    """All positive divisors of ``n``, ascending."""
    small = [d for d in range(1, math.isqrt(n) + 1) if n % d == 0]
    return sorted(set(small + [n // d for d in small]))


def auto_checkpoint_every(n_steps: int, record_every: int) -> int:
    r"""Segment length near :math:`\sqrt{N}` that nests with the record blocks.

    Either a multiple of ``record_every`` dividing ``n_steps`` or a divisor of
    ``record_every``.
    """
    options = [d * record_every for d in divisors(n_steps // record_every)]
    options += divisors(record_every)
    return min(options, key=lambda s: (abs(math.log(s) - 0.5 * math.log(n_steps)), s))


def scan_segments(body: Callable, carry: Any, xs: Any, length: int, segment: int | None):
    """``lax.scan(body, carry, xs, length)`` in segments of ``segment`` steps, each one
    under ``jax.checkpoint`` (``None``: a plain scan). ``segment`` must divide ``length``."""
    if segment is None or segment >= length:
        return jax.lax.scan(body, carry, xs, length=length)
    if length % segment:
        raise ValueError(f"checkpoint segment {segment} must divide {length} steps")
    n_seg = length // segment

    def split(x):
        return x.reshape((n_seg, segment) + x.shape[1:])

    @jax.checkpoint
    def run_segment(c, x):
        return jax.lax.scan(body, c, x, length=segment)

    carry, ys = jax.lax.scan(run_segment, carry, jax.tree_util.tree_map(split, xs),
                             length=n_seg)
    return carry, jax.tree_util.tree_map(lambda y: y.reshape((length,) + y.shape[2:]), ys)


def resolve_observables(observables) -> dict[str, Callable]:
    """Observable functions from names of the registry or a ``{name: fn}`` mapping."""
    if isinstance(observables, dict):
        return dict(observables)
    return observables_lib.get(tuple(observables))


def check_schedule(n_steps: int, record_every: int | None, checkpoint_every):
    """Validate ``n_steps``, ``record_every`` and ``checkpoint_every`` (host side)."""
    for name, value in (("n_steps", n_steps), ("record_every", record_every)):
        if value is None and name == "record_every":
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    record_every = n_steps if record_every is None else record_every
    if n_steps % record_every:
        raise ValueError(f"n_steps ({n_steps}) must be a multiple of record_every "
                         f"({record_every})")
    if checkpoint_every == "auto":
        checkpoint_every = auto_checkpoint_every(n_steps, record_every)
    elif checkpoint_every is not None:
        ok = isinstance(checkpoint_every, int) and checkpoint_every >= 1 and (
            (checkpoint_every % record_every == 0 and n_steps % checkpoint_every == 0)
            or record_every % checkpoint_every == 0)
        if not ok:
            raise ValueError(
                f"checkpoint_every must be 'auto', None, a multiple of record_every "
                f"({record_every}) dividing n_steps ({n_steps}), or a divisor of "
                f"record_every; got {checkpoint_every!r}")
    return record_every, checkpoint_every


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
    n_records = n_steps // record_every
    start = state.step if start is None else start
    g = jnp.asarray(start, jnp.int32) + jnp.arange(n_steps, dtype=jnp.int32)
    per_step = (g, xs)

    def one(carry, gx):
        st, lp = carry
        gi, x = gx
        st, dlp = step(st, params, gi % model.refresh_every == 0, x)
        return (st, lp + dlp), None

    def block(carry, gx):
        inner = checkpoint_every if checkpoint_every and checkpoint_every < record_every \
            else None
        carry, _ = scan_segments(one, carry, gx, record_every, inner)
        st, lp = carry
        recs = {name: fn(model, st, params) for name, fn in obs.items()}
        recs["log_prob"] = lp
        return carry, recs

    def split(x):
        return x.reshape((n_records, record_every) + x.shape[1:])

    outer = None
    if checkpoint_every and checkpoint_every >= record_every:
        outer = checkpoint_every // record_every
    lp0 = jnp.zeros((), state.positions.dtype)
    (state, _), records = scan_segments(block, (state, lp0),
                                        jax.tree_util.tree_map(split, per_step), n_records,
                                        outer)
    return state, records
