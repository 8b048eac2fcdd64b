r"""The static model: which terms a scene compiles, its sample and its initial state.

:class:`Model` is the static half of a simulation (hashable by identity, never
traced): the sample :class:`~nanogel_jax.lattice.Topology`, the integrator, and
switches that decide at trace time which terms exist (kinetics, reformation, the
update scheme and reform law, excluded volume, the loading mode). Numbers a user may
tune live in :class:`~nanogel_jax.params.Params` and are traced. What is built from a
model (its neighbour list, compiled functions, derived models) is kept by the model's
value in :mod:`nanogel_jax.cache`, never in the model.

The one-step function built from a model is in :mod:`nanogel_jax.step`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import (
    cache,
    candidates,
    draws,
    integrators,
    kinetics,
    memory,
    potentials,
)
from . import chemistry as chemistry_lib
from .lattice import UNIT_DIAMETER, Topology, build_topology, initial_bonds
from .params import Params
from .state import BondTable, NetworkState
from .switches import MODEL_DEFAULTS, SAMPLE

LOADINGS = ("free", "stress", "velocity")


@dataclasses.dataclass(frozen=True, eq=False)
class Model:
    """Static configuration of a network simulation (see the module docstring).

    Attributes:
        topology: the sample.
        integrator: ``"rk4"`` (default), ``"heun"`` or ``"euler"``.
        kinetics: Bell rupture/reform on (off: bonds frozen, deterministic dynamics).
        reform: broken bonds may reform and candidates may form (needs ``kinetics``).
        scheme: per-step update, ``"exact"`` two-state (default) or ``"published"``.
        reform_law: ``"published"`` (default) or ``"consistent"`` (see kinetics).
        excluded_volume: never-bonded pairs closer than r_c repel (default off).
        chemistry: which pairs may form bonds (docs/model.md, "Bond chemistry").
            ``"pair"`` (default): the chemistry is a property of the node pair, stable
            with probability P and labile otherwise, drawn at preparation for every
            slot and for every pair the candidate refresh finds later; only labile
            pairs form or reform, so at P = 1 nothing ever forms. ``"any"``: every
            perimeter pair may form a labile bond whatever P.
        loading: ``"free"``, ``"stress"`` (edge forces :math:`\\pm\\sigma H_0` shared
            by the edge nodes) or ``"velocity"`` (right edge fixed, left edge moved at
            ``-2V`` in :math:`\\Delta/\\tau`, V in :math:`d/\\tau`).
        refresh_every: steps between checks of the refresh trigger (default 1: every
            step, which makes the candidate set exact; a refresh runs only when a node
            has moved more than skin/2 since the last one).
        skin: candidates are kept up to :math:`r_c + \\text{skin}`.
        slot_capacity: bond slots (default: 1.5 x the initial pairs, rounded up to 64;
            preparation of a 12x15 sample needs about 1.3 x).
        incident_capacity: slots per perimeter node (default: the most candidate pairs
            of a node in the undeformed sample, at least 8; it grows on overflow).
        force_capacity: entries of the force list, the slots that exert a force without
            excluded volume (connected or once bonded; ``incident.force_table``).
            Default: 1.1 x the initial bonds plus 64, rounded up to 64 (12x15: 1495
            such slots of 2816 in 1728 entries; pairs bond for the first time rarely
            after preparation); at most ``slot_capacity``; it grows on overflow.
        force_incident_capacity: force-list entries per node (default: the most initial
            bonds of a node plus 2, at most ``incident_capacity``; it grows on
            overflow).
        rng: ``"hash"`` (default, counter-based, fused) or ``"threefry"`` (jax.random).
        draw_substeps: fine steps whose draws one step takes (default 1: its own).
            With k, step n uses the draws of steps kn..kn+k-1 combined
            (``draws.substep_uniform``): a run at :math:`\\Delta t = k\\,\\Delta t'` fires
            its events with the random numbers a run at :math:`\\Delta t'` of the same
            seed uses, so the two compare seed by seed with common random numbers (the
            presets: Euler at 0.02 with k = 2 and at 0.04 with k = 4 against RK4 at
            0.01).
    """

    topology: Topology
    integrator: str = MODEL_DEFAULTS["integrator"]
    kinetics: bool = True
    reform: bool = MODEL_DEFAULTS["reform"]
    scheme: str = MODEL_DEFAULTS["scheme"]
    reform_law: str = MODEL_DEFAULTS["reform_law"]
    excluded_volume: bool = MODEL_DEFAULTS["excluded_volume"]
    chemistry: str = MODEL_DEFAULTS["chemistry"]
    loading: str = "free"
    refresh_every: int = MODEL_DEFAULTS["refresh_every"]
    skin: float = MODEL_DEFAULTS["skin"]
    slot_capacity: int | None = None
    incident_capacity: int | None = None
    force_capacity: int | None = None
    force_incident_capacity: int | None = None
    rng: str = "hash"
    draw_substeps: int = MODEL_DEFAULTS["draw_substeps"]

    def __post_init__(self):
        if self.rng not in draws.IMPLS:
            raise ValueError(f"rng must be one of {draws.IMPLS}, got {self.rng!r}")
        k = self.draw_substeps
        if not (isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= 64):
            raise ValueError(f"draw_substeps must be an integer in [1, 64], got {k!r}")
        if not isinstance(self.topology, Topology):
            raise TypeError(f"topology must be a Topology, got {type(self.topology).__name__}")
        integrators.get(self.integrator)
        if self.scheme not in kinetics.SCHEMES:
            raise ValueError(f"scheme must be one of {kinetics.SCHEMES}, got {self.scheme!r}")
        if self.reform_law not in kinetics.REFORM_LAWS:
            raise ValueError(
                f"reform_law must be one of {kinetics.REFORM_LAWS}, got {self.reform_law!r}"
            )
        chemistry_lib.validate_chemistry(self.chemistry)
        if self.loading not in LOADINGS:
            raise ValueError(f"loading must be one of {LOADINGS}, got {self.loading!r}")
        _check_loaded_width(self.topology.cols, self.loading)
        if not (isinstance(self.refresh_every, int) and self.refresh_every >= 1):
            raise ValueError(f"refresh_every must be an integer >= 1, got {self.refresh_every!r}")
        if not self.skin >= 0:
            raise ValueError(f"skin must be >= 0, got {self.skin}")
        _check_sample_memory(self.topology, self.r_keep, self.skin)
        pairs = self.topology.candidate_pairs(self.r_keep)
        if self.incident_capacity is None:
            need = int(np.bincount(pairs.ravel()).max()) if len(pairs) else 0
            object.__setattr__(self, "incident_capacity", max(8, need))
        if not (isinstance(self.incident_capacity, int) and self.incident_capacity >= 1):
            raise ValueError(f"incident_capacity must be an integer >= 1, got "
                             f"{self.incident_capacity!r}")
        if self.slot_capacity is None:
            object.__setattr__(self, "slot_capacity",
                               max(64, 64 * math.ceil(1.5 * len(pairs) / 64)))
        if self.force_capacity is None or self.force_incident_capacity is None:
            bonds = initial_bonds(self.topology, 0)  # those of every seed, but for ties
            if self.force_capacity is None:
                object.__setattr__(self, "force_capacity", min(
                    self.slot_capacity, 64 * math.ceil((1.1 * len(bonds) + 64) / 64)))
            if self.force_incident_capacity is None:
                most = int(np.bincount(bonds.ravel()).max()) if len(bonds) else 0
                object.__setattr__(self, "force_incident_capacity",
                                   min(self.incident_capacity, most + 2))
        for name in ("slot_capacity", "force_capacity", "force_incident_capacity"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")

    def replace(self, **changes) -> Model:
        return dataclasses.replace(self, **changes)

    @property
    def r_keep(self) -> float:
        return self.topology.r_cut + self.skin

    @property
    def neighbor_fn(self):
        """jax-md functions of the unit neighbour list, one object per model value (it is
        static data of every state's list, so equal models must share it)."""
        return cache.cached(self, "model.neighbor_fn", (), lambda: candidates.unit_neighbor_fn(
            self.topology.r_cut, self.skin))

    def state_bytes(self, itemsize: int = 4) -> int:
        """Bytes of one realisation's state at the model's capacities (``memory.state_bytes``;
        the unit neighbour list at an upper bound of its allocation), counted without building
        it."""
        t = self.topology
        return memory.state_bytes(
            self.slot_capacity, t.n_perimeter, self.incident_capacity, t.n_units,
            _unit_neighbour_bound(t, self.skin), itemsize, self.force_capacity,
            self.force_incident_capacity)

    def neighbours0(self, dtype):
        """Unit neighbour list allocated on the host from the undeformed lattice, once per
        dtype (a list built in float32 cannot serve a float64 state)."""
        return cache.cached(self, "model.neighbours0", jnp.dtype(dtype).name,
                            lambda: candidates.allocate_unit_neighbours(
                                self.neighbor_fn,
                                jnp.asarray(self.topology.positions0[:, 0, :], dtype)))

    @property
    def _edge_templates(self):
        """Edge forces per unit stress, clamp velocities per unit speed, and the (unit,
        node) indices of the edge nodes, which the stress pulls and the velocity loading
        clamps (made at trace time, a few host arrays)."""
        t = self.topology
        right, left = t.right_edge, t.left_edge
        force = np.zeros(t.positions0.shape)
        force[right, 0] = t.height0 / right.sum()
        force[left, 0] = -t.height0 / left.sum()
        velocity = np.zeros(t.positions0.shape)
        velocity[left, 0] = -UNIT_DIAMETER  # Delta/tau per unit of V (V in d/tau)
        edge = np.nonzero(left | right)  # (unit, node) indices of the edge nodes
        return force, velocity[edge], edge

    def external_force(self, params: Params):
        r"""Edge forces of the stress loading: total :math:`\pm\sigma H_0` per edge, ``(U,7,2)``."""
        if self.loading != "stress":
            return None
        force, _, _ = self._edge_templates
        return params.stress * jnp.asarray(force, dtype=jnp.result_type(params.stress, float))

    def vector_field(self, t, positions, args, geometry=None):
        r"""Overdamped velocity :math:`\mu (F + F^{ext})`; clamped nodes move as prescribed.

        ``geometry``: the slot components of ``positions`` if already computed.
        """
        bonds, params = args
        f = potentials.network_forces(positions, bonds, params, self.excluded_volume, geometry)
        if self.loading == "stress":
            # Added at the edge nodes by index, not as a template over all nodes: the
            # sum is materialised once instead of being recomputed inside every gather
            # of the next stage (benchmarks/NOTES.md 26), as the velocity clamp below.
            force, _, edge = self._edge_templates
            x_edge = edge + (0,)
            f = f.at[x_edge].add((params.stress * jnp.asarray(force[x_edge], f.dtype))
                                 .astype(f.dtype))
        v = params.mobility * f
        if self.loading == "velocity":
            # An indexed set of the few clamped nodes, not a where() over all nodes: the
            # result is materialised once instead of being recomputed, with a broadcast
            # template, inside every gather of the next stage (NOTES.md 12).
            _, vel, edge = self._edge_templates
            v = v.at[edge].set(params.speed * jnp.asarray(vel, v.dtype))
        return v

    def clamp(self, positions, reference, step, params: Params):
        """Clamped nodes at ``reference + v * step * dt`` (from the counter, never summed)."""
        if self.loading != "velocity":
            return positions
        _, vel, edge = self._edge_templates
        t = step.astype(positions.dtype) * params.dt
        return positions.at[edge].set(
            reference[edge] + params.speed * t * jnp.asarray(vel, positions.dtype))

    def new_pair_labile(self, key, params: Params, dtype):
        """Types of the pairs the candidate refresh inserts into the table of the
        realisation of ``key`` (``chemistry.new_pair_labile``; ``None``: all labile)."""
        return chemistry_lib.new_pair_labile(self.chemistry, key, params.P,
                                             self.topology.n_perimeter, dtype)

    def energy(self, positions, bonds: BondTable, params: Params):
        """Total energy: network plus the potential of the constant edge forces."""
        e = potentials.network_energy(positions, bonds, params, self.excluded_volume)
        ext = self.external_force(params)
        if ext is not None:
            e = e - jnp.sum(ext * positions)
        return e


def _check_loaded_width(cols, loading) -> None:
    if loading != "free" and isinstance(cols, int) and cols < 2:
        raise ValueError(
            f"cols must be >= 2 for loading {loading!r}, got {cols}: in a sample one unit "
            "wide the left and right edges are the same units, so no inter-unit bond "
            "carries the load and the sample cannot fracture")


def _unit_neighbour_bound(topology: Topology, skin: float) -> int:
    """At least the entries per unit of the unit neighbour list (1.5 x the most units
    within its cut-off of any unit)."""
    units = topology.unit_neighbour_counts(candidates.unit_cutoff(topology.r_cut, skin)
                                           + candidates.UNIT_SKIN)
    return math.ceil(1.5 * int(units.max(initial=1)))


def _check_sample_memory(topology: Topology, r_keep: float, skin: float) -> None:
    """Refuse, before any pair is listed, a sample whose building or one realisation's
    compiled run would not fit in this machine's memory (``memory`` module)."""
    counts = topology.candidate_counts(r_keep)
    n_pairs = int(counts.sum()) // 2
    slots, incident = max(64, math.ceil(1.5 * n_pairs)), max(8, int(counts.max(initial=0)))
    state = memory.state_bytes(slots, topology.n_perimeter, incident, topology.n_units,
                               _unit_neighbour_bound(topology, skin),
                               force_slots=slots, force_incident=incident)  # at most these
    need = max(memory.build_bytes(topology.n_units) + 24 * n_pairs, memory.run_bytes(state))
    memory.check_fits(
        f"a {topology.rows}x{topology.cols} sample (r_cut + skin = {r_keep:g}: about "
        f"{n_pairs} candidate pairs, {topology.n_units} units)", need)


def make_model(rows: int, cols: int, **options) -> Model:
    """Build a :class:`Model` for a ``rows x cols`` sample.

    ``options`` are split between :func:`~nanogel_jax.lattice.build_topology` (``row_gap``,
    ``valence``, ``intra_counts``, ``pick_order``, ``r_cut``) and :class:`Model`.
    """
    _check_loaded_width(cols, options.get("loading", "free"))  # before building anything
    topo_keys = (set(SAMPLE) - {"rows", "cols"}) | {"r_cut"}
    topo = build_topology(rows, cols, **{k: v for k, v in options.items() if k in topo_keys})
    return Model(topo, **{k: v for k, v in options.items() if k not in topo_keys})


def init_state(model: Model, seed: int, dtype=None) -> NetworkState:
    """The undeformed sample of realisation ``seed``, all initial bonds labile and connected.

    Preparation step 1 (docs/model.md s.3): bonds from :func:`~nanogel_jax.lattice.initial_bonds`
    (seeded tie-breaks), plus the other candidate pairs closer than r_c + skin.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    dtype = jnp.zeros(()).dtype if dtype is None else jnp.dtype(dtype)
    topo = model.topology
    bonds = candidates.table_from_pairs(
        topo, initial_bonds(topo, int(seed)), topo.candidate_pairs(model.r_keep),
        model.slot_capacity, model.incident_capacity, dtype, model.force_capacity,
        model.force_incident_capacity,
    )
    positions = jnp.asarray(topo.positions0, dtype)
    return NetworkState(
        positions=positions,
        reference=positions,
        bonds=bonds,
        neighbours=model.neighbours0(dtype),
        refreshed_at=positions,
        notch=jnp.array([-1, -1], jnp.int32),
        step=jnp.array(0, jnp.int32),
        key=jax.random.PRNGKey(int(seed)),
        error=jnp.array(0, jnp.int32),
        error_step=jnp.array(-1, jnp.int32),
        stopped=jnp.array(False),
        stop_step=jnp.array(-1, jnp.int32),
        position_residual=jnp.zeros_like(positions),
    )
