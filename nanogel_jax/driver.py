r"""The one scan core: steps in blocks, a record after each block, optional checkpointing.

Every time loop of the package is :func:`scan_blocks`: the network runs of
:func:`nanogel_jax.run` (one compiled chunk of a host loop), the differentiable rollout
of :mod:`nanogel_jax.gradients` and the gel-particle dynamics of :mod:`nanogel_jax.glsm`.
What each one steps, checks and records is its own (functions passed in); how the
steps are scanned, grouped into blocks and checkpointed is here.

Memory of reverse mode. A plain ``lax.scan`` keeps the residuals of every step for the
backward pass, so memory grows linearly with the number of steps :math:`N`. With
``checkpoint_every = S`` the scan runs in segments of ``S`` steps, each under
``jax.checkpoint``: the backward pass stores only the carry at each segment start and
recomputes one segment at a time,

.. math:: \text{memory} \approx \frac{N}{S}\,|\text{state}| + S\,|\text{residuals of a step}|,

smallest near :math:`S \sim \sqrt{N}` (:func:`auto_checkpoint_every`), at the price of
one more forward pass. Measured figures are in ``docs/gradients.md``
(``benchmarks/grad_memory.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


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


def check_schedule(n_steps: int, record_every: int | None, checkpoint_every):
    """Validate ``n_steps``, ``record_every`` and ``checkpoint_every`` (host side).

    Returns ``(record_every, checkpoint_every)`` with the defaults resolved
    (``record_every=None``: one record at the end; ``checkpoint_every="auto"``:
    :func:`auto_checkpoint_every`).
    """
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


def scan_blocks(advance: Callable, finish: Callable, carry: Any, per_step: Any,
                n_records: int, record_every: int, *, checkpoint_every: int | None = None,
                skip: tuple[Callable, Callable] | None = None):
    """``n_records`` blocks of ``record_every`` steps, each followed by a record.

    Args:
        advance: ``advance(carry, x) -> (carry, y)``, one step; ``x`` is the step's slice
            of ``per_step``, ``y`` a per-step output (or ``None``).
        finish: ``finish(carry) -> (carry, record)`` after each block (stop checks,
            observables).
        carry: the initial carry.
        per_step: per-step inputs, a pytree with leading axis ``n_records *
            record_every`` (or ``None``).
        n_records, record_every: blocks, and steps per block.
        checkpoint_every: ``None`` (a plain scan), a divisor of ``record_every``
            (segments inside a block) or a multiple of it dividing the number of steps
            (segments of whole blocks), each segment under ``jax.checkpoint``.
        skip: ``(when, record)``: a block whose carry satisfies ``when(carry)`` (a
            scalar bool) takes no steps (its ``y`` are zeros) and records
            ``record(carry) -> (carry, record)`` instead of ``finish``: a run whose
            members have all stopped costs nothing more.

    Returns:
        ``(carry, records, ys)``: ``records`` stacked along a leading axis
        ``n_records``, ``ys`` along a leading axis of every step.
    """
    n_steps = n_records * record_every
    inner = outer = None
    if checkpoint_every:
        if checkpoint_every < record_every:
            inner = checkpoint_every
        else:
            outer = checkpoint_every // record_every

    def run(c, x):
        c, ys = scan_segments(advance, c, x, record_every, inner)
        c, record = finish(c)
        return c, (record, ys)

    def block(c, x):
        if skip is None:
            return run(c, x)
        when, skipped = skip
        y = jax.eval_shape(advance, c, jax.tree_util.tree_map(lambda a: a[0], x))[1]

        def rest(c):
            c, record = skipped(c)
            return c, (record, jax.tree_util.tree_map(
                lambda s: jnp.zeros((record_every,) + s.shape, s.dtype), y))

        return jax.lax.cond(when(c), rest, lambda c: run(c, x), c)

    xs = jax.tree_util.tree_map(
        lambda x: x.reshape((n_records, record_every) + x.shape[1:]), per_step)
    carry, (records, ys) = scan_segments(block, carry, xs, n_records, outer)
    ys = jax.tree_util.tree_map(lambda y: y.reshape((n_steps,) + y.shape[2:]), ys)
    return carry, records, ys
