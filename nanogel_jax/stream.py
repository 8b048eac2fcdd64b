r"""Many realisations through one batch of fixed shape: a finished member's row takes the
next waiting member.

The realisations of a sweep (every P, stress and seed of a constant-stress design) are
*members*, each with its own seed and its own values of the swept
:class:`~nanogel_jax.params.Params` fields. :func:`stream` runs them through a batch of
``batch_size`` rows, in chunks of ``chunk_steps``:

1. waiting members are prepared ``batch_size`` at a time (``prepare_rows``: one
   compiled preparation for every block, the last one padded);
2. the batch runs one chunk (:func:`~nanogel_jax.simulate.run`; ``stop`` freezes a
   member once its stop observable holds);
3. at the chunk's end every member that has stopped or has run ``n_steps`` steps is
   finished and its row takes the next waiting member; once none waits, the row holds
   a frozen copy of a finished member.

The loop is :func:`nanogel_jax.sweep.run` (the stretch's and the ensemble's), the
refill its ``enter``; the batch keeps its size to the end (``shrink=False``: a smaller
batch would compile another program for the last few chunks).

Every chunk has the batch's shape, so a sweep compiles one loading program whatever
its points, seeds and stresses, and a finished member stops costing work as soon as a
waiting one takes its row (a batch per point instead would run its fractured members
frozen to the end of the horizon). A member's numbers do not depend on its batchmates
or on the chunk at which it entered the batch: its draws are keyed by its own step
counter and its candidate refresh follows its own motion
(``candidates.refresh_if_moved``), so they are bit-identical to a run of the member
alone or of its point as one batch.

The batch is laid over the local devices by :func:`~nanogel_jax.simulate.run` (the
most whose number divides ``batch_size``; one per core on the command line,
:mod:`nanogel_jax.cores`). Finished members are written as they finish (``out``: one
part per chunk end, ``stream-NNNNN``), so an interrupted sweep resumes with the
members it had not finished; those in flight start again from their preparation, with
the same numbers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import capacity, io, sweep
from .model import Model
from .params import Params

PART_PREFIX = "stream-"


@dataclasses.dataclass(frozen=True)
class Finished:
    """What :func:`stream` returns for every member, in member order."""

    stopped: np.ndarray  # (N,) bool: the stop observable held within n_steps
    stop_step: np.ndarray  # (N,) int: the step at which it first held (-1: never)
    digest: np.ndarray  # (N,) the prepared network's digest (scenes.samples.network_digests)


def chunk_length(n_steps: int, record_every: int, most_records: int) -> int:
    """The longest chunk of at most ``most_records`` records that divides ``n_steps``,
    so that a member entering the batch at a chunk's start finishes at one's end."""
    k = max(d for d in range(1, most_records + 1) if n_steps % (d * record_every) == 0)
    return k * record_every


def _writable(tree):
    """A host copy of ``tree`` whose arrays rows can be written into."""
    return jax.tree_util.tree_map(np.array, tree)


def _set_row(tree, row, values) -> None:
    """Write ``values`` (one member) into row ``row`` of a :func:`_writable` batch."""
    def put(x, v):
        x[row] = v
    jax.tree_util.tree_map(put, tree, values)


def _read_parts(folder: Path | None, n: int):
    """Members finished by an earlier, interrupted run of this sweep (``--resume``)."""
    done = {"stopped": np.zeros(n, bool), "stop_step": np.full(n, -1, np.int64),
            "digest": np.zeros(n, object)}
    finished = np.zeros(n, bool)
    if folder is None:
        return done, finished, 0
    names = sorted(p.stem for p in (folder / io.PARTS).glob(f"{PART_PREFIX}*.npz"))
    for name in names:
        part = io.load_part(folder, name)
        m = part["member"]
        for k in done:
            done[k][m] = part[k]
        finished[m] = True
    return done, finished, len(names)


def stream(
    model: Model,
    params: Params,
    values: dict[str, np.ndarray],
    prepare_rows: Callable[[np.ndarray, Params], Any],
    digest: Callable[[Any], np.ndarray],
    *,
    n_steps: int,
    chunk_steps: int,
    record_every: int,
    batch_size: int,
    stop: str | None,
    out: str | Path | None = None,
    progress=False,
) -> Finished:
    """Run every member through one batch (see the module docstring).

    Args:
        model: the loading model.
        params: scalar parameters; each field of ``values`` is replaced per member.
        values: swept field -> per-member values ``(N,)`` (N members).
        prepare_rows: ``prepare_rows(members, params) -> prepared batch`` of the
            members ``members`` (indices, ``batch_size`` of them) with ``params``
            holding their values.
        digest: ``digest(prepared batch) -> (batch_size,)`` keys of the prepared
            networks (members with equal keys started identical).
        n_steps: loading steps of each member (a multiple of ``chunk_steps``).
        chunk_steps: steps per compiled call, a multiple of ``record_every``.
        record_every: steps between stop checks.
        batch_size: rows of the batch (clamped to the number of members).
        stop: boolean observable that finishes a member (``None``: each runs
            ``n_steps``).
        out: run folder to write finished members to, and to resume from.
        progress: a tqdm instance counting member-steps, or False.
    """
    n = len(next(iter(values.values())))
    if n_steps % chunk_steps or chunk_steps % record_every:
        raise ValueError(f"n_steps ({n_steps}) must be a multiple of chunk_steps "
                         f"({chunk_steps}), and that of record_every ({record_every})")
    B = max(1, min(int(batch_size), n))
    done, finished, n_parts = _read_parts(None if out is None else Path(out), n)
    if progress:
        progress.update(int(finished.sum()) * n_steps)
    waiting = list(np.flatnonzero(~finished))
    dtype = jnp.result_type(float)

    def member_params(members):
        return params.replace(**{k: jnp.asarray(v[members], dtype) for k, v in values.items()})

    pool: list[tuple[int, Any]] = []  # prepared members not yet in the batch

    def next_prepared():
        if not pool:
            block = np.asarray(waiting[:B] + [waiting[-1]] * (B - len(waiting[:B])))
            prepared = prepare_rows(block, member_params(block))
            keys = digest(prepared)
            host = jax.tree_util.tree_map(np.asarray, prepared)
            take = min(B, len(waiting))
            pool.extend((int(block[r]), sweep.take_rows(host, r), keys[r]) for r in range(take))
            del waiting[:take]
        return pool.pop(0)

    if not waiting:
        return Finished(**done)
    first = [next_prepared() for _ in range(min(B, len(waiting) + len(pool)))]
    rows = np.asarray([m for m, _, _ in first] + [-1] * (B - len(first)))
    for m, _, key in first:
        done["digest"][m] = key
    state = jax.tree_util.tree_map(lambda *r: np.stack(r), *(
        [row for _, row, _ in first] + [first[0][1]] * (B - len(first))))

    def leave(state, records, count, rows, left):
        real = rows >= 0
        ran = count[np.maximum(rows, 0)] * record_every
        over = real & (np.asarray(state.stopped) | (ran >= n_steps))
        if progress:
            progress.update(int(real.sum()) * chunk_steps + int(np.sum(n_steps - ran[over])))
        if not np.any(over):
            return left
        members = rows[over]
        stopped, stop_step = np.asarray(state.stopped)[over], np.asarray(state.stop_step)[over]
        done["stopped"][members], done["stop_step"][members] = stopped, stop_step
        if out is not None:
            nonlocal n_parts
            io.save_part(out, f"{PART_PREFIX}{n_parts:05d}", {
                "member": members, "stopped": stopped, "stop_step": stop_step,
                "digest": np.asarray([done["digest"][m] for m in members])})
            n_parts += 1
        left = left.copy()
        left[members] = count[members] - 1
        return left

    def enter(state, rows):
        """Waiting members into the rows whose member finished; once none waits, those
        rows frozen (read by no one, they run on another member's parameters)."""
        empty = np.flatnonzero(rows < 0)
        if empty.size and (waiting or pool):
            state, rows = _writable(state), rows.copy()
            for r in empty[:len(waiting) + len(pool)]:
                m, row, key = next_prepared()
                caps = capacity.capacities(state)
                row = capacity.fit_capacities(model, row, caps)
                if capacity.capacities(row) != caps:  # the newcomer's table grew further
                    state = _writable(capacity.fit_capacities(model, state,
                                                              capacity.capacities(row)))
                _set_row(state, r, jax.tree_util.tree_map(np.asarray, row))
                rows[r] = m
                done["digest"][m] = key
        idle = (rows < 0) & ~np.asarray(state.stopped)
        if np.any(idle):
            state = _writable(state)
            state.stopped[idle] = True
        return state, rows, bool(waiting or pool)

    # per-member values, on the host (no conversion program compiled per sweep size)
    sweep.run(model, state, params.replace(**{k: np.asarray(v, np.dtype(dtype)) for k, v in
                                              values.items()}),
              n_steps, record_every=record_every, chunk_steps=chunk_steps, stop=stop,
              leave=leave, n_members=n, rows=rows, enter=enter, shrink=False)
    return Finished(**done)
