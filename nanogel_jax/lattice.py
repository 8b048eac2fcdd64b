r"""Gel-unit geometry and the sample builder (numpy, built once per sample size).

A gel unit is a hexagon of 7 nodes: centre (local index 0) and six perimeter nodes
(local 1..6) at angles :math:`0, 60, \dots, 300^\circ` and distance :math:`\Delta = 1`,
a vertex pointing along x. Its 12 intra springs (6 spokes, 6 ring edges) all rest at
:math:`\Delta` and never break, so they are implicit in the dense ``(units, 7, 2)``
position layout. Units sit in rows: centre spacing 3 along x, and a gap ``row_gap``
(default 1.3) between the facing perimeter nodes of adjacent rows (docs/model.md s.3,
open point: we read "vertical spacing 1.3" as that gap), so the row pitch is
:math:`\sqrt{3} + 1.3`.

Indexing: unit ``u = row * cols + col``; perimeter index ``p = 6 u + (k - 1)`` for
local node ``k`` in 1..6. Inter-unit bonds only ever join perimeter nodes.

Valence cap (docs/model.md s.2, open point): each node subtends at most ``valence = 5``
interactions. Default reading (``intra_counts=False``): the cap counts inter-unit
bonds only, so a perimeter node may hold **5** of them; the only reading under which
the dual-crosslinked sample fractures later than the all-stable one
(``docs/reproduction.md``). The other reading (``intra_counts=True``: the three intra
springs of a perimeter node count) leaves it 2. In the undeformed lattice a perimeter
node has at most 3 candidate partners within :math:`r_c`, so the cap of 5 never binds in
preparation step 1 (every candidate pair is bonded); the cap of 2 does, and it limits
how many bonds a node may reform under load.
The initial network (preparation step 1) bonds every perimeter pair of different
units closer than :math:`r_c` within the cap, taking pairs shortest first with ties
broken by a seeded draw (``pick_order="shortest"``, default) or in a seeded random
order (``pick_order="random"``).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
from scipy.spatial import cKDTree

from . import cache
from .parameters import DEFAULTS
from .switches import SAMPLE, SAMPLE_DEFAULTS

SQRT3 = math.sqrt(3.0)
# The unit of pulling speeds: d = 2 Delta, the diameter of a gel unit (speeds in d/tau).
UNIT_DIAMETER = 2.0
N_LOCAL = 7
N_PERIM = 6
INTRA_PER_UNIT = 12
# Local perimeter nodes facing left (120, 180, 240 deg) and right (0, 60, 300 deg).
LEFT_FACING = (3, 4, 5)
RIGHT_FACING = (1, 2, 6)
# Tolerance for "closer than r_c": lattice pairs at exactly 2.0 are not bonded.
_CUT_TOL = 1e-9


def unit_offsets() -> np.ndarray:
    """Local node positions of one undeformed unit, shape ``(7, 2)``."""
    ang = np.deg2rad(60.0 * np.arange(6))
    return np.vstack([[0.0, 0.0], np.stack([np.cos(ang), np.sin(ang)], axis=1)])


@dataclasses.dataclass(frozen=True, eq=False)
class Topology:
    """Static description of a rows x cols sample (numpy arrays, fixed shapes).

    Attributes:
        rows, cols: sample size; ``n_units = rows * cols``.
        positions0: undeformed node positions, ``(n_units, 7, 2)``.
        unit_row, unit_col: row and column of each unit, ``(n_units,)``.
        left_edge, right_edge: boolean masks ``(n_units, 7)`` of the outward-facing
            perimeter nodes of the first / last unit of each row (where edge loads and
            clamps act).
        height0: undeformed height :math:`H_0` = top-most minus bottom-most node y.
        length0: undeformed length :math:`L_0` = mean x of right-edge nodes minus mean
            x of left-edge nodes.
        inter_valence: the most inter-unit bonds a perimeter node may hold.
        valence, intra_counts, pick_order, r_cut, row_gap: the builder's choices.
        notch_columns: columns ``c`` for which the bottom-row unit pair ``(c, c+1)``
            may be notched.
    """

    rows: int
    cols: int
    positions0: np.ndarray
    unit_row: np.ndarray
    unit_col: np.ndarray
    left_edge: np.ndarray
    right_edge: np.ndarray
    height0: float
    length0: float
    inter_valence: int
    valence: int
    intra_counts: bool
    pick_order: str
    r_cut: float
    row_gap: float

    @property
    def n_units(self) -> int:
        return self.rows * self.cols

    @property
    def n_nodes(self) -> int:
        return self.n_units * N_LOCAL

    @property
    def n_perimeter(self) -> int:
        return self.n_units * N_PERIM

    @property
    def n_intra(self) -> int:
        return self.n_units * INTRA_PER_UNIT

    @property
    def notch_columns(self) -> np.ndarray:
        return np.arange(max(self.cols - 1, 0))

    @property
    def perimeter_positions0(self) -> np.ndarray:
        return self.positions0[:, 1:, :].reshape(-1, 2)

    def perimeter_unit(self) -> np.ndarray:
        """Unit index of every perimeter node, ``(n_perimeter,)``."""
        return np.repeat(np.arange(self.n_units), N_PERIM)

    def candidate_pairs(self, r_max: float, positions: np.ndarray | None = None) -> np.ndarray:
        """All perimeter pairs ``(i, j)``, ``i < j``, of different units closer than ``r_max``.

        Returns an int array ``(n_pairs, 2)`` of perimeter indices in lexicographic order
        (a k-d tree search, for building, not for the compiled loop).
        """
        if positions is None:  # the undeformed sample's: once per topology and r_max
            return cache.cached(self, "lattice.candidate_pairs", float(r_max),
                                lambda: self._candidate_pairs(r_max, self.perimeter_positions0))
        return self._candidate_pairs(r_max, np.asarray(positions))

    def _candidate_pairs(self, r_max: float, pp: np.ndarray) -> np.ndarray:
        unit = self.perimeter_unit()
        ij = cKDTree(pp).query_pairs(r_max, output_type="ndarray").astype(np.int64)
        ij = np.sort(ij, axis=1)
        d = np.linalg.norm(pp[ij[:, 0]] - pp[ij[:, 1]], axis=-1)
        ij = ij[(d < r_max - _CUT_TOL) & (unit[ij[:, 0]] != unit[ij[:, 1]])]
        pairs = ij[np.lexsort((ij[:, 1], ij[:, 0]))].astype(np.int32).reshape(-1, 2)
        pairs.setflags(write=False)  # shared by every caller of a cached list
        return pairs

    def candidate_counts(self, r_max: float) -> np.ndarray:
        """An upper bound on the candidate pairs of each perimeter node of the undeformed
        sample, ``(n_perimeter,)``: the other perimeter nodes within ``r_max``, its own
        unit's included, counted without listing the pairs (memory estimates)."""
        pp = self.perimeter_positions0
        return cKDTree(pp).query_ball_point(pp, r_max, return_length=True) - 1

    def unit_neighbour_counts(self, r_max: float) -> np.ndarray:
        """Unit centres within ``r_max`` of each unit centre (itself included)."""
        centres = self.positions0[:, 0, :]
        return cKDTree(centres).query_ball_point(centres, r_max, return_length=True)

    def notch_pair_slots(self, pairs: np.ndarray, column: int) -> np.ndarray:
        """Mask of ``pairs`` joining bottom-row units ``column`` and ``column + 1``."""
        ua, ub = column, column + 1  # bottom row: unit index equals column
        unit = self.perimeter_unit()
        a, b = unit[pairs[:, 0]], unit[pairs[:, 1]]
        return ((a == ua) & (b == ub)) | ((a == ub) & (b == ua))


def build_topology(
    rows: int,
    cols: int,
    *,
    row_gap: float = SAMPLE_DEFAULTS["row_gap"],
    valence: int = SAMPLE_DEFAULTS["valence"],
    intra_counts: bool = SAMPLE_DEFAULTS["intra_counts"],
    pick_order: str = SAMPLE_DEFAULTS["pick_order"],
    r_cut: float = DEFAULTS["r_cut"],
) -> Topology:
    """Build the static topology of a ``rows x cols`` sample (docs/model.md s.3).

    Raises ``ValueError`` (naming the argument and its range) for rows or cols < 1,
    a non-positive row gap, a valence that leaves no inter-unit bond, an unknown pick
    order, or a cut-off not above the node distance.
    """
    for name, v in (("rows", rows), ("cols", cols), ("valence", valence)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{name} must be an integer, got {type(v).__name__}")
    if rows < 1:
        raise ValueError(f"rows must be >= 1, got {rows}")
    if cols < 1:
        raise ValueError(f"cols must be >= 1, got {cols}")
    if not row_gap > 0:
        raise ValueError(f"row_gap must be > 0, got {row_gap}")
    if not r_cut > 1.0:
        raise ValueError(f"r_cut must be > 1 (the node distance), got {r_cut}")
    if pick_order not in SAMPLE["pick_order"].choices:
        raise ValueError(f"pick_order must be one of {SAMPLE['pick_order'].choices}, got "
                         f"{pick_order!r}")
    inter_valence = valence - 3 if intra_counts else valence
    if inter_valence < 1:
        raise ValueError(
            f"valence must leave at least one inter-unit bond per perimeter node "
            f"(valence >= {4 if intra_counts else 1}), got {valence}"
        )
    pitch = SQRT3 + row_gap
    unit_row, unit_col = np.divmod(np.arange(rows * cols), cols)
    centres = np.stack([3.0 * unit_col, pitch * unit_row], axis=1).astype(float)
    positions0 = centres[:, None, :] + unit_offsets()[None, :, :]
    left = np.zeros((rows * cols, N_LOCAL), bool)
    right = np.zeros((rows * cols, N_LOCAL), bool)
    left[np.ix_(unit_col == 0, LEFT_FACING)] = True
    right[np.ix_(unit_col == cols - 1, RIGHT_FACING)] = True
    ys = positions0[..., 1]
    height0 = float(ys.max() - ys.min())
    length0 = float(positions0[right][:, 0].mean() - positions0[left][:, 0].mean())
    return Topology(
        rows=int(rows),
        cols=int(cols),
        positions0=positions0,
        unit_row=unit_row,
        unit_col=unit_col,
        left_edge=left,
        right_edge=right,
        height0=height0,
        length0=length0,
        inter_valence=int(inter_valence),
        valence=int(valence),
        intra_counts=bool(intra_counts),
        pick_order=pick_order,
        r_cut=float(r_cut),
        row_gap=float(row_gap),
    )


def initial_bonds(topology: Topology, seed: int) -> np.ndarray:
    """Preparation step 1: the initial bonded pairs of one realisation, ``(n, 2)``.

    Every perimeter pair of different units closer than :math:`r_c` is a candidate;
    candidates are taken in ``topology.pick_order`` (shortest first with ties broken by
    a draw from ``seed``, or a seeded random order) and bonded while both nodes have
    free inter-unit valence.
    """
    pairs = topology.candidate_pairs(topology.r_cut)
    pp = topology.perimeter_positions0
    length = np.linalg.norm(pp[pairs[:, 1]] - pp[pairs[:, 0]], axis=1)
    tie = np.random.default_rng(seed).random(len(pairs))
    if topology.pick_order == "shortest":
        order = np.lexsort((tie, np.round(length, 9)))
    else:
        order = np.argsort(tie)
    free = [topology.inter_valence] * topology.n_perimeter
    chosen = []
    # the greedy pass is sequential: over Python ints, about 3x faster than numpy scalars
    for k, (i, j) in zip(order.tolist(), pairs[order].tolist(), strict=True):
        if free[i] > 0 and free[j] > 0:
            free[i] -= 1
            free[j] -= 1
            chosen.append(k)
    return pairs[np.sort(np.asarray(chosen, dtype=int))]


def bond_census(topology: Topology, bonds: np.ndarray) -> dict[str, int]:
    """Count bonds by (rounded) length and direction: horizontal, vertical, diagonal.

    Direction from the unit pair: same row -> ``horizontal``; same column ->
    ``vertical``; otherwise ``diagonal``.
    """
    pp = topology.perimeter_positions0
    unit = topology.perimeter_unit()
    counts: Counter[str] = Counter()
    for i, j in bonds:
        ua, ub = unit[i], unit[j]
        if topology.unit_row[ua] == topology.unit_row[ub]:
            direction = "horizontal"
        elif topology.unit_col[ua] == topology.unit_col[ub]:
            direction = "vertical"
        else:
            direction = "diagonal"
        length = float(np.linalg.norm(pp[j] - pp[i]))
        counts[f"{direction} r={length:.3f}"] += 1
    return dict(sorted(counts.items()))
