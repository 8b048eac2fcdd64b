r"""Many members through one batch: a finished member leaves it, a waiting one takes its
row, and once none waits the batch shrinks to :math:`B, B/2, B/4, \dots`

The loop under every scene's realisations: the pull whose fractured realisations stop
costing work (:func:`~nanogel_jax.scenes.stretch.run_stretch`, and the rate sweep
through it), the constant-stress sweep whose finished rows take waiting members
(:func:`~nanogel_jax.stream.stream`: ``creep``, ``weibull``) and the ensemble chunk
(:func:`~nanogel_jax.ensemble.run_ensemble`). :func:`run` runs the batch in chunks of
``chunk_steps`` with :func:`~nanogel_jax.simulate.run` (one compiled program per batch
shape, whatever the members' parameter values), keeps every member's records
(``(N, records)``, on the member's own clock, whatever row it is in), and at each chunk's end
asks the caller's ``leave`` which members have finished and at which record. A finished
member leaves; its later records repeat the one it finished at (a frozen member's
observables no longer change, and a pull past a confirmed fracture measures nothing).
The caller's ``enter`` puts waiting members into the freed rows. Once none waits, the
batch is compacted to the smallest of :func:`compaction_sizes` that holds the members
still running, filled up with copies of one of them whose records are dropped, so a run
compiles at most :math:`\log_2 B` more programs. A member's numbers do not depend on its
batchmates, its row or its entry chunk (its draws are keyed by its own step counter), so
they are those of a run of the member alone, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import numpy as np

from . import distributed, simulate
from .model import Model
from .params import Params

CALL_STEPS = 20_000
"""Most steps of one compiled call within a chunk (one record at least): a Ctrl-C or
SIGTERM takes effect when the running call returns, so a slow pull whose chunk is
millions of steps still stops within about one record's worth."""


def call_steps(n: int, record_every: int) -> int:
    """Steps of each compiled call of a chunk of ``n`` steps: the most whole records,
    up to :data:`CALL_STEPS` steps (one record at least), that divide the chunk into
    equal calls (so a chunk compiles one program, and its numbers are those of one
    call over the whole chunk)."""
    k = n // record_every
    most = max(1, min(k, CALL_STEPS // record_every))
    return record_every * max(d for d in range(1, most + 1) if k % d == 0)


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


def run(
    model: Model,
    state,
    params: Params,
    n_steps: int,
    *,
    record_every: int,
    chunk_steps: int,
    observables: tuple[str, ...] = (),
    leave: Callable | None = None,
    stop: str | None = None,
    n_members: int | None = None,
    rows=None,
    enter: Callable | None = None,
    shrink: bool = True,
    start=None,
    on_chunk: Callable | None = None,
    progress=False,
):
    """Run every member for ``n_steps`` of its own, or until it leaves.

    Args:
        model, params: as :func:`~nanogel_jax.simulate.run`; a leaf of ``params`` with a
            leading axis of ``n_members`` holds one value per member.
        state: the batch, row ``r`` holding member ``r`` (or, with ``start``, the
            running batch of an interrupted run).
        n_steps: steps of each member.
        record_every: steps between records.
        chunk_steps: steps between two looks at who has finished (a multiple of
            ``record_every``).
        observables: names of :data:`~nanogel_jax.observables.OBSERVABLES` to record.
        leave: ``leave(state, records, count, rows, left) -> left`` after every chunk
            (and once at ``start``): ``left[m]`` is the record at which member ``m``
            finished (-1: running), ``count[m]`` the records it has run, ``rows`` the
            member of each row of ``state`` (-1: a filling row, or one whose member
            had left). A member that has run ``n_steps`` leaves by itself.
        stop: a boolean observable that freezes a member on the device
            (:func:`~nanogel_jax.simulate.run`).
        n_members: members in all (default: the rows of ``state``); those not in the
            batch wait for ``enter``.
        rows: the member of each row of ``state`` (default: row ``r`` holds member
            ``r``; -1: a row with no member, for ``enter`` to fill).
        enter: ``enter(state, rows) -> (state, rows, more)`` after every leaving (and
            before the first chunk): puts waiting members into the rows whose member
            left (``rows`` -1), ``more`` saying whether members still wait. While they
            do, the batch keeps its size.
        shrink: compact the batch once no member waits.
        start: ``(records, steps done, rows)`` of an interrupted run whose running batch
            ``state`` is (every member at ``steps done``), to continue it with the
            numbers of an uninterrupted one.
        on_chunk: ``on_chunk(state, records, steps done, rows)`` after every chunk, with
            the rows of that chunk (to write a checkpoint); ``steps done`` counts the
            batch's steps.
        progress: a tqdm instance counting steps, or False.

    Returns:
        ``(state, records, left, steps done)``: records maps each observable to
        ``(N, records)``, record ``k`` of a member after its own step
        ``(k + 1) * record_every``, those after ``left[m]`` repeating that one.
    """
    if n_steps % record_every or chunk_steps % record_every:
        raise ValueError(f"n_steps ({n_steps}) and chunk_steps ({chunk_steps}) must be "
                         f"multiples of record_every ({record_every})")
    n_rec = n_steps // record_every
    rows = np.arange(int(np.shape(state.step)[0])) if rows is None else np.asarray(rows)
    if n_members is None:
        n_members = len(next(iter(start[0].values()))) if start is not None else len(rows)
    records: dict[str, np.ndarray] = {}
    count = np.zeros(n_members, int)
    done = 0
    if start is not None:  # the running batch may have fewer rows than members
        width = np.shape(next(iter(start[0].values())))[1]
        records = {k: np.concatenate([np.asarray(v), np.zeros(
            (n_members, n_rec - width) + np.shape(v)[2:], np.asarray(v).dtype)], 1)
            for k, v in start[0].items()}
        done, rows = int(start[1]), np.asarray(start[2])
        count[:] = done // record_every
    left = np.full(n_members, -1)

    def view():
        width = int(count.max())
        return {k: r[:, :width] for k, r in records.items()}

    def finish(state, left):
        if leave is not None:
            left = leave(state, view(), count, rows, left)
        return np.where((left < 0) & (count >= n_rec), count - 1, left)

    if start is not None:
        left = finish(state, left)
    sizes = compaction_sizes(len(rows), distributed.n_local_devices())
    more = False
    while True:
        rows = np.where((rows >= 0) & (left[np.maximum(rows, 0)] < 0), rows, -1)
        if enter is not None:
            state, rows, more = enter(state, rows)
        live = np.flatnonzero(rows >= 0)
        if live.size == 0:
            break
        if shrink and not more:
            compacted = compact(rows, live, sizes, pad=live[0])
            if compacted is not None:
                keep, rows = compacted
                state = take_rows(state, keep)
        real = rows >= 0
        source = np.where(real, rows, rows[real][0])  # the filling: a copy of a member
        p = params if np.array_equal(source, np.arange(n_members)) else member_params(
            params, source, n_members)
        n = min(chunk_steps, n_steps - record_every * int(count[rows[real]].max()))
        state, traj = simulate.run(model, state, p, n, record_every=record_every,
                                   chunk_steps=call_steps(n, record_every),
                                   observables=observables, stop=stop,
                                   progress=progress or False)
        k = n // record_every
        for name, r in traj.records.items():
            if name not in records:
                records[name] = np.zeros((n_members, n_rec) + r.shape[2:], r.dtype)
            out = records[name]
            for row in np.flatnonzero(real):
                m = rows[row]
                out[m, count[m]:count[m] + k] = r[row]
        count[rows[real]] += k
        done += n
        left = finish(state, left)
        repeat_after(view(), left)
        if on_chunk is not None:
            on_chunk(state, view(), done, rows)
    return state, view(), left, done
