r"""A batch whose finished members leave it: it shrinks to :math:`B, B/2, B/4, \dots`

The loop under a pull whose fractured realisations stop costing work
(:func:`~nanogel_jax.scenes.stretch.run_stretch`) and under an ensemble chunk whose
stopped members do (:func:`~nanogel_jax.ensemble.run_ensemble`). :func:`run_shrinking`
runs the batch in chunks of ``chunk_steps`` with :func:`~nanogel_jax.simulate.run`,
keeps every member's records (``(N, records)`` arrays, one row per member, whatever row
of the running batch it is in), and at each chunk's end asks the caller's ``leave``
which members have finished and at which record. A finished member leaves the batch;
its later records repeat the one it finished at (a frozen member's observables no
longer change, and a pull past a confirmed fracture measures nothing). Once few enough
are left, the batch is compacted to the smallest of :func:`compaction_sizes` that holds
the members still running, filled up with copies of one of them whose records are
dropped, so a run compiles at most :math:`\log_2 B` more programs. A member's numbers do
not depend on its batchmates (its draws are keyed by its own step counter), so they are
those of the full batch bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import numpy as np

from . import distributed, simulate
from .model import Model
from .params import Params


def compaction_sizes(batch: int, n_dev: int) -> list[int]:
    r"""The fixed sizes a batch of ``batch`` members shrinks to as its members finish:
    :math:`B, B/2, B/4, \dots`, each rounded up to a multiple of the ``n_dev`` devices
    (so a compacted batch compiles at most :math:`\log_2 B` more programs)."""
    sizes, b = [], batch
    while True:
        b_dev = n_dev * math.ceil(b / n_dev)
        if not sizes or b_dev < sizes[-1]:
            sizes.append(b_dev)
        if b_dev <= n_dev:
            return sizes
        b = b // 2


def compact(rows: np.ndarray, live: np.ndarray, sizes: list[int], pad: int):
    """``(keep, rows)`` of a batch whose rows ``live`` (indices) are still running: the
    smallest of ``sizes`` that holds them, filled up with row ``pad``, and the member of
    each kept row (``rows`` gives the member of each row now; -1 for the filling).
    ``None`` when no size smaller than the batch holds them."""
    size = next(s for s in reversed(sizes) if s >= live.size)
    if size >= len(rows):
        return None
    keep = np.concatenate([live, np.full(size - live.size, pad)])
    return keep, np.where(np.arange(size) < live.size, rows[keep], -1)


def take_rows(tree, rows):
    """Rows ``rows`` of every leaf with a batch axis, on the host (the next
    :func:`~nanogel_jax.simulate.run` lays them over the devices)."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[rows] if np.ndim(x) else x, tree)


def member_params(params: Params, source: np.ndarray, n_members: int) -> Params:
    """``params`` of the members ``source`` (one per row of the running batch): every
    leaf with a member axis (leading size ``n_members``) is taken at those rows."""
    def take(x):
        return np.asarray(x)[source] if np.ndim(x) and np.shape(x)[0] == n_members else x

    return jax.tree_util.tree_map(take, params)


def repeat_after(records: dict, left: np.ndarray) -> None:
    """Records of each member after record ``left[m]`` repeat that one (in place)."""
    for m in np.flatnonzero(left >= 0):
        for r in records.values():
            r[m, left[m] + 1:] = r[m, left[m]]


def run_shrinking(
    model: Model,
    state,
    params: Params,
    n_steps: int,
    *,
    record_every: int,
    chunk_steps: int,
    observables: tuple[str, ...],
    leave: Callable,
    stop: str | None = None,
    start=None,
    on_chunk: Callable | None = None,
    progress=False,
):
    """Run the members of ``state`` for ``n_steps`` or until every one has left.

    Args:
        model, params: as :func:`~nanogel_jax.simulate.run`; a leaf of ``params`` with a
            leading axis of the members' number holds one value per member.
        state: the batch, one row per member (or, with ``start``, the running batch of
            an interrupted run).
        n_steps: steps of the whole run.
        record_every: steps between records.
        chunk_steps: steps between two looks at who has finished (a multiple of
            ``record_every``).
        observables: names of :data:`~nanogel_jax.observables.OBSERVABLES` to record.
        leave: ``leave(state, records, steps done, rows, left) -> left`` after every
            chunk (and once at ``start``): ``left[m]`` is the record at which member
            ``m`` finished (-1: running); ``rows`` gives the member of each row of
            ``state`` (-1: a filling row, or one whose member had left).
        stop: a boolean observable that freezes a member on the device
            (:func:`~nanogel_jax.simulate.run`).
        start: ``(records, steps done, rows)`` of an interrupted run whose running batch
            ``state`` is, to continue it with the numbers of an uninterrupted one.
        on_chunk: ``on_chunk(state, records, steps done, rows)`` after every chunk, with
            the rows of that chunk (to write a checkpoint).
        progress: a tqdm instance counting steps, or False.

    Returns:
        ``(state, records, left, steps done)``: records maps each observable to
        ``(N, records run)``, those of a member after ``left[m]`` repeating that one.
    """
    if n_steps % record_every or chunk_steps % record_every:
        raise ValueError(f"n_steps ({n_steps}) and chunk_steps ({chunk_steps}) must be "
                         f"multiples of record_every ({record_every})")
    rows = np.arange(int(np.shape(state.step)[0]))
    records: dict[str, np.ndarray] = {}
    done = 0
    if start is not None:  # the running batch may have fewer rows than members
        records = {k: np.array(v) for k, v in start[0].items()}
        done, rows = int(start[1]), np.asarray(start[2])
    n_members = len(next(iter(records.values()))) if records else len(rows)
    left = np.full(n_members, -1)
    if start is not None:
        left = leave(state, records, done, rows, left)
    sizes = compaction_sizes(n_members, distributed.n_local_devices())
    while done < n_steps and not np.all(left >= 0):
        rows = np.where((rows >= 0) & (left[np.maximum(rows, 0)] < 0), rows, -1)
        live = np.flatnonzero(rows >= 0)
        if live.size == 0:
            break
        compacted = compact(rows, live, sizes, pad=live[0])
        if compacted is not None:
            keep, rows = compacted
            state = take_rows(state, keep)
        source = np.where(rows >= 0, rows, rows[rows >= 0][0])  # the filling: a copy
        p = params if np.array_equal(source, np.arange(n_members)) else member_params(
            params, source, n_members)
        n = min(chunk_steps, n_steps - done)
        state, traj = simulate.run(model, state, p, n, record_every=record_every,
                                   observables=observables, stop=stop,
                                   progress=progress or False)
        real = rows >= 0
        for k, r in traj.records.items():
            part = np.zeros((n_members,) + r.shape[1:], r.dtype)
            part[rows[real]] = r[real]
            records[k] = part if k not in records else np.concatenate([records[k], part], 1)
        done += n
        left = leave(state, records, done, rows, left)
        repeat_after(records, left)
        if on_chunk is not None:
            on_chunk(state, records, done, rows)
    return state, records, left, done
