"""Trajectory files that OVITO, ASE and VMD open: one realisation's states as extended XYZ
(:func:`write_extxyz`, through ASE) or GSD (:func:`write_gsd`, through the ``gsd``
package, HOOMD's schema).

Extended XYZ
------------

Each frame holds every node of the sample (``7 * n_units``: per unit its centre, then
its six perimeter nodes counter-clockwise from 0 degrees) at ``z = 0``, in units of
Delta, with the species ``C`` for unit centres and ``N`` for perimeter nodes (labels
only, no chemistry) and per-node columns

* ``unit``: the gel unit the node belongs to;
* ``stable_bonds``, ``labile_bonds``: connected inter-unit bonds of the node (a slot
  ``occupied`` with connected weight above 1/2, as the observables count them);

and per-frame values (``step`` and whatever the caller adds, e.g. ``strain``). The
bonds themselves vary in number from frame to frame, which extended XYZ cannot hold;
their counts per node colour a fracture in OVITO (Color coding by ``labile_bonds``).
Writing needs ASE (``pip install nanogel_jax[files]``).

GSD
---
The same nodes and species (particle types ``C``, ``N``) with the bonds themselves,
which GSD holds per frame: bond types ``intra`` (the 12 springs of every unit: six
spokes, six ring edges), ``stable`` and ``labile`` (the connected inter-unit bonds of
the frame), so OVITO draws the network and its fracture directly. The box is 2-D
(``dimensions = 2``), one box for all frames that holds every frame's nodes, centred on
the origin (positions are shifted by ``log/nanogel/origin``, the same in every frame);
per-frame values go to ``log/nanogel/<name>`` and the node's unit to
``log/particles/nanogel/unit``. Writing needs ``gsd`` (``pip install
nanogel_jax[files]``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .lattice import N_LOCAL, N_PERIM

SPECIES = ("C",) + ("N",) * N_PERIM
BOND_TYPES = ("intra", "stable", "labile")
FORMATS = ("extxyz", "gsd")


def node_columns(state) -> dict[str, np.ndarray]:
    """Positions ``(7U, 3)`` and the per-node columns of one unbatched state."""
    positions = np.asarray(state.positions, float)
    n_units = positions.shape[0]
    if positions.ndim != 3:
        raise ValueError(f"a trajectory frame is one realisation: state.positions must be "
                         f"(units, 7, 2), got {positions.shape} (take one member of a batch)")
    b = state.bonds
    connected = np.asarray(b.occupied) & (np.asarray(b.weight) > 0.5)
    labile = np.asarray(b.labile)
    counts = {}
    for name, mask in (("stable_bonds", connected & ~labile), ("labile_bonds", connected & labile)):
        ends = np.concatenate([np.asarray(b.i)[mask], np.asarray(b.j)[mask]])
        per_perimeter = np.bincount(ends, minlength=n_units * N_PERIM).reshape(n_units, N_PERIM)
        counts[name] = np.concatenate([np.zeros((n_units, 1), int), per_perimeter],
                                      axis=1).reshape(-1)
    xyz = np.concatenate([positions, np.zeros(positions.shape[:2] + (1,))], axis=-1)
    return {"positions": xyz.reshape(-1, 3),
            "unit": np.repeat(np.arange(n_units), N_LOCAL), **counts}


def _frames_and_info(states, info):
    """``(states, info)`` as lists, one dict of per-frame values per state."""
    states = list(states)
    info = [{} for _ in states] if info is None else list(info)
    if len(info) != len(states):
        raise ValueError(f"info needs one dict per state: {len(info)} for {len(states)} states")
    return states, info


def write_extxyz(path, states, info: list[dict] | None = None) -> Path:
    """Write ``states`` (unbatched, one sample) as the frames of an extended XYZ file.

    ``info``: one dict of per-frame numbers for each state (``step`` is always written).
    Returns the path. Raises ``ValueError`` for states of different samples.
    """
    try:
        import ase
        import ase.io
    except ImportError:
        raise ImportError("writing extended XYZ needs ASE: pip install 'nanogel_jax[files]' "
                          "(or pip install ase)") from None
    states, info = _frames_and_info(states, info)
    frames = []
    for state, extra in zip(states, info, strict=True):
        cols = node_columns(state)
        if frames and len(cols["unit"]) != len(frames[0]):
            raise ValueError("the states of one trajectory must be of one sample "
                             f"({len(frames[0])} nodes, then {len(cols['unit'])})")
        n_units = len(cols["unit"]) // N_LOCAL
        atoms = ase.Atoms(SPECIES * n_units, positions=cols["positions"], pbc=False)
        for name in ("unit", "stable_bonds", "labile_bonds"):
            atoms.new_array(name, cols[name].astype(np.int64))
        atoms.info["step"] = int(np.asarray(state.step))
        atoms.info.update({k: (int(v) if isinstance(v, (int, np.integer)) else float(v))
                           for k, v in extra.items()})
        frames.append(atoms)
    path = Path(path)
    ase.io.write(path, frames, format="extxyz")
    return path


def _intra_springs(n_units: int) -> np.ndarray:
    """``(12 n_units, 2)`` node indices of every unit's spokes and ring edges."""
    k = np.arange(N_PERIM)
    local = np.concatenate([np.stack([np.zeros(N_PERIM, int), 1 + k], axis=1),
                            np.stack([1 + k, 1 + (k + 1) % N_PERIM], axis=1)])
    return (local[None] + N_LOCAL * np.arange(n_units)[:, None, None]).reshape(-1, 2)


def bond_groups(state) -> tuple[np.ndarray, np.ndarray]:
    """``(group (M, 2), typeid (M,))`` of one unbatched state: its intra springs and its
    connected inter-unit bonds, as node indices of :func:`node_columns` and indices of
    :data:`BOND_TYPES`."""
    n_units = np.asarray(state.positions).shape[0]
    b = state.bonds
    connected = np.asarray(b.occupied) & (np.asarray(b.weight) > 0.5)
    node = lambda p: N_LOCAL * (p // N_PERIM) + 1 + p % N_PERIM  # noqa: E731
    inter = np.stack([node(np.asarray(b.i)[connected]), node(np.asarray(b.j)[connected])],
                     axis=1)
    intra = _intra_springs(n_units)
    typeid = np.concatenate([np.zeros(len(intra), int),
                             np.where(np.asarray(b.labile)[connected], 2, 1)])
    return np.concatenate([intra, inter]).astype(np.int32), typeid.astype(np.uint32)


def write_gsd(path, states, info: list[dict] | None = None) -> Path:
    """Write ``states`` (unbatched, one sample) as the frames of a GSD file (see the
    module docstring); ``info`` as for :func:`write_extxyz`. Returns the path."""
    try:
        import gsd.hoomd
    except ImportError:
        raise ImportError("writing GSD needs the gsd package: pip install "
                          "'nanogel_jax[files]' (or pip install gsd)") from None
    states, info = _frames_and_info(states, info)
    columns = [node_columns(state) for state in states]
    if len({len(c["unit"]) for c in columns}) > 1:
        raise ValueError("the states of one trajectory must be of one sample")
    xy = np.concatenate([c["positions"][:, :2] for c in columns])
    lo, hi = xy.min(axis=0) - 2.0, xy.max(axis=0) + 2.0
    origin = (lo + hi) / 2
    box = [float(hi[0] - lo[0]), float(hi[1] - lo[1]), 0.0, 0.0, 0.0, 0.0]
    path = Path(path)
    with gsd.hoomd.open(path, mode="w") as trajectory:
        for state, cols, extra in zip(states, columns, info, strict=True):
            frame = gsd.hoomd.Frame()
            frame.configuration.step = int(np.asarray(state.step))
            frame.configuration.dimensions = 2
            frame.configuration.box = box
            n = len(cols["unit"])
            frame.particles.N = n
            frame.particles.types = ["C", "N"]
            frame.particles.typeid = np.tile([0] + [1] * N_PERIM, n // N_LOCAL).astype(
                np.uint32)
            position = cols["positions"].astype(np.float32)
            position[:, :2] -= origin
            frame.particles.position = position
            group, typeid = bond_groups(state)
            frame.bonds.N = len(group)
            frame.bonds.types = list(BOND_TYPES)
            frame.bonds.group = group
            frame.bonds.typeid = typeid
            frame.log["nanogel/origin"] = np.asarray(origin, np.float64)
            frame.log["particles/nanogel/unit"] = cols["unit"].astype(np.int32)
            for k, v in extra.items():
                frame.log[f"nanogel/{k}"] = np.asarray([v], np.float64)
            trajectory.append(frame)
    return path


def write(path, states, info: list[dict] | None = None) -> Path:
    """Write a trajectory in the format of ``path``'s suffix (``.extxyz`` or ``.gsd``)."""
    suffix = Path(path).suffix.lstrip(".")
    if suffix not in FORMATS:
        raise ValueError(f"trajectory file {path}: the suffix must be one of "
                         f"{', '.join('.' + f for f in FORMATS)}")
    return (write_gsd if suffix == "gsd" else write_extxyz)(path, states, info)
