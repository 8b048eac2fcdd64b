"""State files: a :class:`~nanogel_jax.state.NetworkState` (one realisation or a batch)
saved to ``.npz`` and loaded back bit for bit.

A prepared sample can be kept and reused (the 12x15 preparation costs more than a
short run), and a long run checkpointed. The file holds every array leaf of the state
and a header: the format version, the package version, the sample (rows x cols) and
the floating dtype. :func:`load_state` refuses, with a message naming what differs, a
file of another format version, another sample or another precision than asked for;
the static parts of the state (the neighbour-list functions) come from the model it is
loaded for. A file of format 1 (written before the bond table carried its force list)
is read too: its force list is derived from its slots on loading; so is a file of
format 2 (written before the state carried its position residual,
``NetworkState.position_residual``), whose residual is zero, and a file of format 2 or
3 (written before the force list kept its slots' nodes, ``BondTable.force_i`` and
``force_j``), whose nodes are read from its slots.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import incident, io
from .model import Model, init_state
from .state import FORCE_LIST_FIELDS, NetworkState

FORMAT = 4


def _header(model: Model, state: NetworkState, prepared: dict | None) -> dict:
    from . import __version__

    t = model.topology
    header = {"format": FORMAT, "nanogel_jax": __version__, "sample": [t.rows, t.cols],
              "dtype": jnp.dtype(state.positions.dtype).name,
              "batch": list(np.shape(state.step)),
              "leaves": len(jax.tree_util.tree_leaves(state))}
    if prepared is not None:
        header["prepared"] = prepared
    return header


def state_arrays(model: Model, state: NetworkState,
                 prepared: dict | None = None) -> dict[str, np.ndarray]:
    """The arrays of a state file: ``header`` and one ``leaf_<i>`` per array leaf (to be
    written with other arrays into one file, as the checkpoints of a pull are).
    ``prepared``: how the state was prepared (JSON-able; ``nanogel prepare`` records its
    options and seeds), kept in the header."""
    if not isinstance(state, NetworkState):
        raise TypeError(f"state must be a NetworkState, got {type(state).__name__}")
    leaves = jax.tree_util.tree_leaves(state)
    return {"header": np.array(json.dumps(_header(model, state, prepared))),
            **{f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)}}


def state_from_arrays(arrays, model: Model, dtype=None, source: str = "the file"):
    """The state of :func:`state_arrays`' output (see :func:`load_state`)."""
    header = json.loads(str(arrays["header"]))
    if header.get("format") not in (1, 2, 3, FORMAT):
        raise ValueError(f"{source} has state format {header.get('format')!r}; this "
                         f"version reads formats 1 to {FORMAT}")
    t = model.topology
    if header["sample"] != [t.rows, t.cols]:
        raise ValueError(f"{source} holds a {header['sample'][0]}x{header['sample'][1]} "
                         f"sample, the model is {t.rows}x{t.cols}")
    want = jnp.dtype(jnp.zeros(()).dtype if dtype is None else dtype).name
    if header["dtype"] != want:
        raise ValueError(f"{source} holds a {header['dtype']} state, {want} was asked for "
                         f"(enable x64 or pass dtype={header['dtype']!r})")
    template = init_state(model, 0, want)
    if header["format"] < 4:  # the same leaves without the force list's nodes
        template = template.replace(bonds=template.bonds.replace(force_i=None, force_j=None))
    if header["format"] < 3:  # ... without the position residual
        template = template.replace(position_residual=None)
    if header["format"] == 1:  # ... and without the force list
        template = template.replace(bonds=template.bonds.replace(
            **dict.fromkeys(FORCE_LIST_FIELDS)))
    treedef = jax.tree_util.tree_structure(template)
    n = treedef.num_leaves
    if header["leaves"] != n or any(f"leaf_{i}" not in arrays for i in range(n)):
        raise ValueError(f"{source} holds {header['leaves']} arrays, a state has {n}")
    leaves = [jnp.asarray(arrays[f"leaf_{i}"]) for i in range(n)]
    state = jax.tree_util.tree_unflatten(treedef, leaves)
    if header["format"] < 3:
        state = state.replace(position_residual=jnp.zeros_like(state.positions))
    if header["format"] == 1:
        return _with_force_list(model, state)
    return _with_force_nodes(state) if header["format"] < 4 else state


def _with_force_nodes(state: NetworkState) -> NetworkState:
    """``state`` (one realisation or a batch) with the nodes of its force list's slots
    (0 for an empty entry) read from its slots."""
    b = state.bonds
    held = b.force_slot < b.capacity
    at = jnp.minimum(b.force_slot, b.capacity - 1)

    def nodes(ends):
        return jnp.where(held, jnp.take_along_axis(ends, at, axis=-1), 0).astype(jnp.int32)

    return state.replace(bonds=b.replace(force_i=nodes(b.i), force_j=nodes(b.j)))


def _with_force_list(model: Model, state: NetworkState) -> NetworkState:
    """``state`` (one realisation or a batch) with its force list derived from its slots,
    in the model's capacities or larger where its slots need more."""
    b = jax.tree_util.tree_map(np.asarray, state.bonds)
    listed = incident.exerts_force(b)
    n_p = b.incident.shape[-1]
    per_node = [np.bincount(np.concatenate([i[k], j[k]]), minlength=n_p).max(initial=0)
                for i, j, k in zip(b.i.reshape(-1, b.i.shape[-1]),
                                   b.j.reshape(-1, b.j.shape[-1]),
                                   listed.reshape(-1, listed.shape[-1]), strict=True)]
    F = min(b.i.shape[-1], max(model.force_capacity,
                               64 * -(-int(listed.sum(-1).max(initial=0)) // 64)))
    Mf = max(model.force_incident_capacity, int(max(per_node, default=0)))

    def relist(bonds):
        return incident.list_forces(bonds, F, Mf)[0]

    for _ in state.step.shape:
        relist = jax.vmap(relist)
    return state.replace(bonds=relist(state.bonds))


def save_state(path: str | Path, model: Model, state: NetworkState,
               prepared: dict | None = None) -> Path:
    """Write ``state`` of ``model`` to ``path`` (atomically; ``.npz``); ``prepared``: an
    optional record of how it was prepared, kept in the header (:func:`read_header`)."""
    return io.write_npz(path, **state_arrays(model, state, prepared))


def _arrays(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} is not a nanogel_jax state file ({exc})") from None
    if "header" not in arrays:
        raise ValueError(f"{path} is not a nanogel_jax state file (no header)")
    return arrays


def read_header(path: str | Path) -> dict:
    """The header of the state file ``path`` (format, package version, sample, dtype,
    batch shape, and the preparation record where one was saved)."""
    return json.loads(str(_arrays(Path(path))["header"]))


def load_state(path: str | Path, model: Model, dtype=None) -> NetworkState:
    """The state saved in ``path``, for ``model`` (``dtype``: the precision expected,
    default the current default float). ``ValueError`` naming the difference when the
    file does not fit."""
    return state_from_arrays(_arrays(Path(path)), model, dtype, source=str(path))
