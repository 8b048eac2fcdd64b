r"""Ensembles: many realisations and parameter values through one compiled program.

The members of an ensemble are the Cartesian product of the seeds and the swept
parameter values, e.g. seeds x P x stress; member ``n`` is prepared from
``init_state(model, seed_n)`` with its own values of the swept :class:`Params` leaves
(a leading batch axis on those leaves, so a new point of a sweep is a new traced value,
not a recompilation). :func:`run_ensemble` then

1. splits the members between processes (:mod:`nanogel_jax.distributed`), and each
   process's share into chunks of a fixed ``batch_size`` (the last one padded by
   repeating a member whose results are dropped), so every chunk has the same shape;
2. lays each chunk over the local devices (``NamedSharding`` on a ``"batch"`` mesh
   axis), prepares it (:func:`~nanogel_jax.scenes.prepare.prepare`) and runs the
   loading phase with :func:`~nanogel_jax.simulate.run` (``vmap`` inside one compiled
   call; with ``stop`` a member freezes when its stop observable first holds and a
   block is skipped once all have);
3. every ``compact_every`` steps drops the finished members on the host and goes on
   with the unfinished ones filled up to the next of a few fixed sizes
   :math:`B, B/2, B/4, \dots` (:mod:`nanogel_jax.sweep`: finished members stop
   costing work, with at most :math:`\log_2 B` extra compilations). A frozen member's
   observables no longer change, so its remaining records repeat its last one, as they
   would unfrozen;
4. streams each finished chunk to the run folder (``io.sweep_part``), so an
   interrupted run resumes at the first unfinished chunk with bit-identical numbers;
5. gathers the shares of all processes (process 0 writes the folder).

Memory: :func:`estimate_memory` compiles the loading program for 1 and 2 members and
reads XLA's ``memory_analysis()`` (arguments + outputs + temporaries - aliased):
:math:`M(B) \approx M_0 + B\,m`, with the records of the whole run added to ``m``.
A ``memory_budget`` in bytes per device gives ``batch_size`` :math:`= n_{dev}
\lfloor (\text{budget} - M_0)/m \rfloor`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import cache, distributed, io, simulate
from . import observables as observables_lib
from .model import Model, init_state
from .params import Params, validate
from .scenes.prepare import prepare
from .state import stack_states
from .step import REFRESH_GROUP

COMMAND = "ensemble"
_FIELDS = tuple(f.name for f in dataclasses.fields(Params))


@dataclasses.dataclass(frozen=True)
class Members:
    """Who is in the ensemble: ``seeds (N,)`` and each swept field's values ``(N,)``."""

    seeds: np.ndarray
    values: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.seeds)

    def take(self, index) -> Members:
        return Members(self.seeds[index], {k: v[index] for k, v in self.values.items()})


def members(seeds, sweep: dict[str, Any] | None = None) -> Members:
    """The product seeds x values of every swept field, seeds outermost, in ``sweep``
    order (member ``n`` of seeds x P x stress is ``((s n_P) + p) n_stress + q``)."""
    seeds = np.asarray(seeds)
    if seeds.ndim != 1 or seeds.size == 0 or not np.issubdtype(seeds.dtype, np.integer) \
            or np.any(seeds < 0):
        raise ValueError(f"seeds must be a non-empty 1-D sequence of non-negative integers, "
                         f"got {seeds.tolist()!r}")
    sweep = dict(sweep or {})
    unknown = sorted(set(sweep) - set(_FIELDS))
    if unknown:
        raise ValueError(f"sweep: unknown parameter(s) {unknown}; Params fields are {_FIELDS}")
    axes = [seeds.tolist()] + [np.atleast_1d(np.asarray(v, float)).tolist() for v in sweep.values()]
    if any(len(a) == 0 for a in axes):
        raise ValueError("sweep: every swept parameter needs at least one value")
    grid = np.array(list(itertools.product(*axes)), dtype=object).reshape(-1, len(axes))
    values = {k: grid[:, n + 1].astype(float) for n, k in enumerate(sweep)}
    return Members(grid[:, 0].astype(np.int64), values)


def batched_params(params: Params, values: dict[str, np.ndarray], dtype) -> Params:
    """``params`` with each swept field replaced by its per-member values ``(B,)``."""
    return params.replace(**{k: jnp.asarray(v, dtype) for k, v in values.items()})


@dataclasses.dataclass(frozen=True)
class MemoryEstimate:
    """Device bytes of the loading program: ``fixed + B * per_realisation``."""

    per_realisation: int
    fixed: int

    def batch_for(self, budget: int) -> int:
        """Most members per device within ``budget`` bytes (raises if not even one fits)."""
        n = (budget - self.fixed) // self.per_realisation
        if n < 1:
            raise ValueError(
                f"memory_budget = {budget} bytes per device is too small for one "
                f"realisation: it needs at least {self.fixed + self.per_realisation} bytes "
                f"({self.fixed} fixed + {self.per_realisation} per realisation)")
        return int(n)


def _program_bytes(model, state, params, n_steps, record_every, names, stop) -> int:
    fn = simulate._chunk_fn(model, n_steps, record_every, names, False, False, True,
                            simulate._params_axes(params), stop)
    m = fn.lower(state, params, jnp.int32(0), None).compile().memory_analysis()
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
               - m.alias_size_in_bytes)


def estimate_memory(model: Model, params: Params, n_steps: int, record_every: int,
                    observables: tuple[str, ...] = (), stop: str | None = None,
                    sweep: tuple[str, ...] = (), dtype=None) -> MemoryEstimate:
    """Bytes per realisation and fixed bytes of the loading phase (see the module
    docstring): two compilations of one recording block, for G + 1 and 2 (G + 1) members,
    plus the records of all ``n_steps // record_every`` blocks. G is the batch refresh's
    group (``step.REFRESH_GROUP``): a batch larger than G has a gathered branch of G
    members, so from G + 1 on the bytes are linear in the batch (below, the estimate is
    an upper bound). Kept per model value and arguments (``cache``)."""
    one = init_state(model, 0, dtype)
    dtype = one.positions.dtype
    G = REFRESH_GROUP + 1

    def estimate():
        sizes = []
        for b in (G, 2 * G):
            p = batched_params(params, {k: np.full(b, getattr(params, k)) for k in sweep}, dtype)
            sizes.append(_program_bytes(model, stack_states([one] * b), p, record_every,
                                        record_every, tuple(observables), stop))
        obs = observables_lib.get(tuple(observables))
        shapes = jax.eval_shape(lambda s: {n: f(model, s, params) for n, f in obs.items()}, one)
        record = sum(math.prod(x.shape) * x.dtype.itemsize
                     for x in jax.tree_util.tree_leaves(shapes))
        per = -(-(sizes[1] - sizes[0]) // G)  # rounded up
        return MemoryEstimate(per + record * (n_steps // record_every - 1),
                              sizes[0] - G * per)

    key = (n_steps, record_every, tuple(observables), stop, tuple(sweep), str(dtype))
    return cache.cached(model, "ensemble.memory", key, estimate)


@dataclasses.dataclass
class EnsembleResult:
    """What an ensemble run returns (on every process).

    Attributes:
        members: seeds and swept values, ``N`` members.
        records: observable -> ``(N, n_records, ...)``; record ``k`` after step
            ``(k + 1) * record_every`` of the loading phase.
        stop_step: ``(N,)`` loading step at which ``stop`` first held (-1: never).
        record_every: steps between records.
        batch_size: members per chunk (all devices of a process together).
        memory: the memory estimate, if one was made.
    """

    members: Members
    records: dict[str, np.ndarray]
    stop_step: np.ndarray
    record_every: int
    batch_size: int
    memory: MemoryEstimate | None = None

    def at_stop(self, name: str) -> np.ndarray:
        """``(N, ...)`` value of observable ``name`` when the member stopped (NaN if never).

        A stopped member is frozen, so its last record is its value at the stop."""
        last = self.records[name][:, -1].astype(float)
        return np.where(self._stopped_mask(last.ndim), last, np.nan)

    def _stopped_mask(self, ndim: int):
        return (self.stop_step >= 0).reshape((-1,) + (1,) * (ndim - 1))


def _run_chunk(model, params, chunk: Members, *, n_steps, record_every, names, stop,
               n_equilibrate, notch, compact_every, dtype, sharding) -> dict:
    """Prepare and load one chunk; returns ``records``, ``stop_step`` per member row.

    The stopped members leave the batch every ``compact_every`` steps
    (:func:`nanogel_jax.sweep.run`); their remaining records repeat their
    last one, as a frozen member's would."""
    from . import sweep

    B = len(chunk)
    state = stack_states([init_state(model, int(s), dtype) for s in chunk.seeds])
    p = batched_params(params, chunk.values, state.positions.dtype)
    state, p = distributed.shard_batch(state, sharding), distributed.shard_batch(p, sharding)
    state = prepare(model, state, p, n_equilibrate=n_equilibrate, notch=notch)
    stop_step = np.full(B, -1, np.int64)

    def leave(state, records, count, rows, left):
        real = rows >= 0
        stop_step[rows[real]] = np.asarray(state.stop_step)[real]
        if stop is None:
            return left
        left = left.copy()
        stopped = rows[real & np.asarray(state.stopped)]
        left[stopped] = np.where(left[stopped] < 0, count[stopped] - 1, left[stopped])
        return left

    _, records, _, _ = sweep.run(
        model, state, p, n_steps, record_every=record_every, chunk_steps=compact_every,
        observables=names, leave=leave, stop=stop)
    n_rec = n_steps // record_every
    for name, r in records.items():  # all stopped early: the rest repeats the last record
        records[name] = np.concatenate(
            [r, np.repeat(r[:, -1:], n_rec - r.shape[1], axis=1)], axis=1)
    return {"records": records, "stop_step": stop_step}


def _check_positive_int(name, value, allow_none=True):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _model_options(model: Model) -> dict:
    t = model.topology
    opts = {f.name: getattr(model, f.name) for f in dataclasses.fields(model)
            if f.name != "topology"}
    return {"rows": t.rows, "cols": t.cols, "row_gap": t.row_gap, "valence": t.valence,
            "intra_counts": t.intra_counts, "pick_order": t.pick_order, "r_cut": t.r_cut, **opts}


def run_ensemble(
    model: Model,
    params: Params,
    n_steps: int,
    seeds,
    sweep: dict[str, Any] | None = None,
    *,
    record_every: int | None = None,
    observables: tuple[str, ...] = ("strain",),
    stop: str | None = "fractured",
    n_equilibrate: int | None = None,
    notch: bool | None = None,
    batch_size: int | None = None,
    memory_budget: int | None = None,
    compact_every: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
    dtype=None,
) -> EnsembleResult:
    """Prepare and load every member of seeds x ``sweep`` (see the module docstring).

    Args:
        model: the loading model (``loading="stress"`` or ``"velocity"`` for the scenes).
        params: scalar parameters; the fields named in ``sweep`` are replaced per member.
        n_steps: loading steps (a multiple of ``record_every``).
        seeds: realisation seeds.
        sweep: Params field -> values, e.g. ``{"P": [0.8, 1.0], "stress": [...]}``.
        record_every: steps between records (default ``n_steps``).
        observables: names from :data:`~nanogel_jax.observables.OBSERVABLES` to record.
        stop: boolean observable that freezes a member (``None``: run every member
            to ``n_steps``).
        n_equilibrate, notch: preparation options (defaults of ``prepare``).
        batch_size: members per compiled chunk (a multiple of the local devices;
            clamped, with a warning, to this process's share).
        memory_budget: bytes per device; sets ``batch_size`` from
            :func:`estimate_memory` (give one of the two, or neither for one chunk).
        compact_every: steps between compactions of finished members (a multiple of
            ``record_every``; default about an eighth of the run).
        out: run folder; chunks are streamed to it and ``ensemble.npz`` and
            ``result.json`` are written by process 0.
        resume: continue an interrupted run in ``out`` from its finished chunks.
        progress: show a progress bar over chunks.
        dtype: float dtype of the state (default: JAX's default float).
    """
    if not isinstance(model, Model):
        raise TypeError(f"model must be a nanogel_jax.Model, got {type(model).__name__}")
    validate(params)
    who = members(seeds, sweep)
    for k, v in who.values.items():
        for x in np.unique(v):
            validate(params.replace(**{k: float(x)}))
    n_steps = _check_positive_int("n_steps", n_steps, allow_none=False)
    record_every = n_steps if record_every is None else _check_positive_int(
        "record_every", record_every)
    if n_steps % record_every:
        raise ValueError(f"n_steps ({n_steps}) must be a multiple of record_every "
                         f"({record_every})")
    names = tuple(observables)
    observables_lib.get(names + ((stop,) if stop else ()))
    if compact_every is None:
        n_rec = n_steps // record_every
        compact_every = record_every * next(d for d in range(math.ceil(n_rec / 8), n_rec + 1)
                                            if n_rec % d == 0)
    compact_every = _check_positive_int("compact_every", compact_every, allow_none=False)
    if compact_every % record_every:
        raise ValueError(f"compact_every ({compact_every}) must be a multiple of record_every "
                         f"({record_every})")
    batch_size = _check_positive_int("batch_size", batch_size)
    if memory_budget is not None:
        if batch_size is not None:
            raise ValueError("give batch_size or memory_budget, not both")
        if isinstance(memory_budget, bool) or not isinstance(memory_budget, (int, np.integer)) \
                or memory_budget < 1:
            raise ValueError(f"memory_budget must be a positive number of bytes, got "
                             f"{memory_budget!r}")

    n_dev = distributed.n_local_devices()
    start, share = distributed.process_share(len(who))
    memory = None
    if memory_budget is not None:
        memory = estimate_memory(model, params, n_steps, record_every, names, stop,
                                 tuple(who.values), dtype)
        batch_size = n_dev * memory.batch_for(int(memory_budget))
    share_padded = n_dev * math.ceil(share / n_dev)
    if batch_size is None:
        batch_size = share_padded
    if batch_size > share_padded and memory is None:
        warnings.warn(f"batch_size {batch_size} is larger than the {share} members of this "
                      f"process; clamped to {share_padded}", stacklevel=2)
    batch_size = min(batch_size, share_padded)
    batch_size = n_dev * math.ceil(batch_size / n_dev)
    n_chunks = math.ceil(share / batch_size)

    folder = None
    if out is not None:
        options = {"model": _model_options(model), "params": params.to_dict(),
                   "seeds": who.seeds, "sweep": {k: list(np.atleast_1d(v)) for k, v in
                                                 (sweep or {}).items()},
                   "n_steps": n_steps, "record_every": record_every, "observables": names,
                   "stop": stop, "n_equilibrate": n_equilibrate, "notch": notch,
                   "batch_size": batch_size, "compact_every": compact_every,
                   "processes": jax.process_count(), "devices": n_dev,
                   "dtype": str(jnp.dtype(dtype) if dtype else jnp.zeros(()).dtype)}
        if jax.process_index() == 0:
            folder = io.open_run_folder(out, COMMAND, options, resume)
        distributed.barrier("ensemble-folder")
        if folder is None:
            folder = io.open_run_folder(out, COMMAND, options, resume=True)

    sharding = distributed.batch_sharding()
    # every chunk has batch_size rows: members past the end repeat the last real one
    index = np.minimum(start + np.arange(n_chunks * batch_size), len(who) - 1)
    chunks = range(n_chunks)
    if progress:
        from tqdm.auto import tqdm

        chunks = tqdm(chunks, unit="chunk")
    parts = []
    for c in chunks:
        chunk = who.take(index[c * batch_size:(c + 1) * batch_size])

        def compute(chunk=chunk):
            res = _run_chunk(model, params, chunk, n_steps=n_steps, record_every=record_every,
                             names=names, stop=stop, n_equilibrate=n_equilibrate, notch=notch,
                             compact_every=compact_every, dtype=dtype, sharding=sharding)
            return {"stop_step": res["stop_step"],
                    **{f"record_{k}": v for k, v in res["records"].items()}}

        if folder is None:
            parts.append(compute())
        else:
            parts.append(io.sweep_part(folder, f"p{jax.process_index()}-chunk{c:05d}", compute)[0])
    local = {k: np.concatenate([part[k] for part in parts])[:share] for k in parts[0]}
    gathered = {k: v[:len(who)] for k, v in distributed.gather(local).items()}
    result = EnsembleResult(
        members=who, records={k: gathered[f"record_{k}"] for k in names},
        stop_step=gathered["stop_step"], record_every=record_every, batch_size=batch_size,
        memory=memory)
    if folder is not None and jax.process_index() == 0:
        _write(folder, result)
    return result


def _write(folder: Path, result: EnsembleResult) -> None:
    m = result.members
    io.write_npz(folder / "ensemble.npz", seeds=m.seeds, stop_step=result.stop_step,
                 **{f"value_{k}": v for k, v in m.values.items()},
                 **{f"record_{k}": v for k, v in result.records.items()})
    summary = {"members": len(m), "stopped": int(np.sum(result.stop_step >= 0)),
               "batch_size": result.batch_size, "record_every": result.record_every,
               "versions": io.versions()}
    if result.memory is not None:
        summary["bytes_per_realisation"] = result.memory.per_realisation
        summary["bytes_fixed"] = result.memory.fixed
    io.write_json(folder / io.RESULT, summary)
