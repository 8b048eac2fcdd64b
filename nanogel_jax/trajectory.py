"""Trajectory files that OVITO, ASE and VMD open: extended XYZ of one realisation's states.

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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .lattice import N_LOCAL, N_PERIM

SPECIES = ("C",) + ("N",) * N_PERIM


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
    states = list(states)
    info = [{} for _ in states] if info is None else list(info)
    if len(info) != len(states):
        raise ValueError(f"info needs one dict per state: {len(info)} for {len(states)} states")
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
