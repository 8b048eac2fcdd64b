r"""A fair numpy implementation of the same model, the script a capable user would write.

Same physics and defaults as ``nanogel_jax`` (docs/model.md): LSM springs
:math:`U = \tfrac{\kappa_b}{2}(r^2 + a/r)` for the 12 intra springs of every unit and
the inter-unit slots (cut-off :math:`r_c`, broken once-bonded pairs repel), Bell
kinetics with the exact two-state update in log space and the published reform law,
valence cap, candidate refresh (``scipy.spatial.cKDTree``) once a node has moved more
than skin/2 since the last one (the Verlet criterion, as in ``nanogel_jax``),
RK4, velocity loading with clamped edges placed from the step counter. Fully
vectorised: fancy-index gathers, ``np.bincount`` for the per-node sums, one
``Generator.random`` call per step; the (rare) formation proposals are checked against
the valence cap in a short loop over the proposals only.

It starts from a state prepared by ``nanogel_jax`` (:func:`from_state`) so both codes
time the same sample with the same bond table; ``forces`` agrees with
``nanogel_jax.potentials.network_forces`` to rounding (checked in ``throughput.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

LSM_A = 2.0
N_LOCAL, N_PERIM = 7, 6
_LOG_KDT_MAX = 30.0


@dataclasses.dataclass
class Sim:
    x: np.ndarray  # (N, 2) node positions, node n = 7 u + k
    x_ref: np.ndarray  # (N, 2) clamp reference
    intra: np.ndarray  # (E, 2) intra springs (node indices)
    si: np.ndarray  # (C,) slot ends (node indices)
    sj: np.ndarray
    occupied: np.ndarray
    weight: np.ndarray
    labile: np.ndarray
    bonded: np.ndarray
    clamped: np.ndarray  # (N,) bool
    clamp_velocity: np.ndarray  # (N, 2) per unit of V
    unit_of: np.ndarray  # (N,) unit of each node
    perimeter: np.ndarray  # (Np,) node indices of perimeter nodes
    valence: int
    p: dict
    step: int = 0
    x_refreshed: np.ndarray | None = None  # positions at the last candidate refresh
    rng: np.random.Generator = dataclasses.field(default_factory=lambda: np.random.default_rng(0))


def from_state(model, state, params, seed: int = 0) -> Sim:
    """Convert one prepared ``nanogel_jax`` state (velocity loading) to a :class:`Sim`."""
    U = model.topology.n_units
    x = np.asarray(state.positions, np.float64).reshape(-1, 2)
    base = 7 * np.arange(U)[:, None]
    k = np.arange(1, 7)
    spokes = np.stack([np.broadcast_to(base, (U, 6)), base + k], -1)
    ring = np.stack([base + k, base + np.roll(k, -1)], -1)
    intra = np.concatenate([spokes, ring], axis=1).reshape(-1, 2)
    b = state.bonds

    def node(p):  # perimeter index -> node index
        p = np.asarray(p)
        return 7 * (p // N_PERIM) + 1 + p % N_PERIM

    t = model.topology
    clamped = (t.left_edge | t.right_edge).reshape(-1)
    vel = np.zeros((U * 7, 2))
    vel[t.left_edge.reshape(-1), 0] = -2.0
    return Sim(
        x=x.copy(), x_ref=np.asarray(state.reference, np.float64).reshape(-1, 2).copy(),
        intra=intra, si=node(b.i), sj=node(b.j), occupied=np.asarray(b.occupied).copy(),
        weight=np.asarray(b.weight, np.float64).copy(), labile=np.asarray(b.labile).copy(),
        bonded=np.asarray(b.bonded).copy(), clamped=clamped, clamp_velocity=vel,
        unit_of=np.repeat(np.arange(U), 7), perimeter=node(np.arange(U * N_PERIM)),
        valence=t.inter_valence, p={f: float(np.asarray(v)) for f, v in
                                    dataclasses.asdict(params).items()},
        step=int(np.asarray(state.step)), rng=np.random.default_rng(seed),
    )


def forces(sim: Sim, x):
    """Network force on every node ``(N, 2)``: intra springs plus inter slots."""
    p = sim.p
    n = len(x)
    a, b = sim.intra[:, 0], sim.intra[:, 1]
    d = x[b] - x[a]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    g = -p["kappa"] * (r - 0.5 * LSM_A / (r * r)) / r  # F(r)/r on the b end
    fd = g[:, None] * d
    fx = np.bincount(b, fd[:, 0], n) - np.bincount(a, fd[:, 0], n)
    fy = np.bincount(b, fd[:, 1], n) - np.bincount(a, fd[:, 1], n)
    # inter-unit slots
    d = x[sim.sj] - x[sim.si]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    live = sim.occupied & (r > 0) & (r < p["r_cut"])
    rs = np.where(live, r, 1.0)
    w = sim.weight * sim.occupied
    h = sim.occupied & sim.bonded
    k = p["kappa_inter"]
    g = w * (-k * (rs - 0.5 * LSM_A / (rs * rs))) + (1 - w) * h * (0.5 * k * LSM_A / (rs * rs))
    g = np.where(live, g / rs, 0.0)
    fd = g[:, None] * d
    fx += np.bincount(sim.sj, fd[:, 0], n) - np.bincount(sim.si, fd[:, 0], n)
    fy += np.bincount(sim.sj, fd[:, 1], n) - np.bincount(sim.si, fd[:, 1], n)
    return np.stack([fx, fy], axis=1)


def velocity(sim: Sim, x):
    v = sim.p["mobility"] * forces(sim, x)
    v[sim.clamped] = sim.p["speed"] * sim.clamp_velocity[sim.clamped]
    return v


def kinetics(sim: Sim):
    """One Bell step, exact two-state scheme, published reform law, valence cap."""
    p = sim.p
    d = sim.x[sim.sj] - sim.x[sim.si]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    r = np.where(sim.occupied, r, 1.0)  # empty slots (0, 0) have r = 0
    k = p["kappa_inter"]
    log_nu = 0.5 * np.log(k / p["mass"])
    tension = np.maximum(0.0, k * (r - 0.5 * LSM_A / (r * r)))
    log_kr = log_nu + p["r0"] * tension / p["kT"] - np.where(sim.labile, p["U0_labile"],
                                                             p["U0_stable"])
    xr = r - 1.0
    with np.errstate(divide="ignore"):
        log_pref = np.log(np.where(sim.labile, p["reform_labile"], p["reform_stable"]))
    log_kf = log_nu + log_pref + k * xr * (p["r0"] - 0.5 * xr) / p["kT"]
    connected = sim.occupied & (sim.weight > 0.5)
    log_k = np.logaddexp(log_kr, log_kf)
    relax = -np.expm1(-np.exp(np.minimum(log_k + np.log(p["dt"]), _LOG_KDT_MAX)))
    own = np.where(connected, log_kr, log_kf)
    prob = np.exp(own - log_k) * relax
    event = sim.rng.random(len(r)) < prob
    breaks = connected & (event | (r >= p["r_cut"]))
    stays = connected & ~breaks
    proposed = np.flatnonzero(sim.occupied & ~connected & (r < p["r_cut"]) & event)
    if len(proposed):
        count = np.bincount(np.concatenate([sim.si[connected], sim.sj[connected]]),
                            minlength=len(sim.x))
        for s in proposed:  # valence counted before this step's events
            a, b = sim.si[s], sim.sj[s]
            if count[a] < sim.valence and count[b] < sim.valence:
                count[a] += 1
                count[b] += 1
                stays[s] = True
    sim.weight = stays.astype(np.float64)
    sim.bonded |= stays


def refresh(sim: Sim, skin: float):
    """Keep bonded/once-bonded slots and candidates within r_c + skin; add new ones."""
    r_keep = sim.p["r_cut"] + skin
    d = sim.x[sim.sj] - sim.x[sim.si]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    keep = sim.occupied & (sim.bonded | (sim.weight > 0) | (r < r_keep))
    pts = sim.x[sim.perimeter]
    pairs = cKDTree(pts).query_pairs(r_keep, output_type="ndarray")
    a, b = sim.perimeter[pairs[:, 0]], sim.perimeter[pairs[:, 1]]
    other = sim.unit_of[a] != sim.unit_of[b]
    a, b = np.minimum(a, b)[other], np.maximum(a, b)[other]
    n = len(sim.x)
    have = set((sim.si[keep] * n + sim.sj[keep]).tolist())
    code = a * n + b
    new = np.array([c not in have for c in code.tolist()], bool)
    free = np.flatnonzero(~keep)
    m = min(new.sum(), len(free))
    slots = free[:m]
    sim.occupied = keep.copy()
    sim.weight = np.where(keep, sim.weight, 0.0)
    sim.bonded = keep & sim.bonded
    sim.labile = np.where(keep, sim.labile, True)
    sim.occupied[slots] = True
    sim.si[slots], sim.sj[slots] = a[new][:m], b[new][:m]
    sim.x_refreshed = sim.x.copy()


def run(sim: Sim, n_steps: int, kinetics_on: bool = True, skin: float = 0.2):
    """``n_steps`` RK4 steps (kinetics first, as in ``nanogel_jax.step.make_step``)."""
    dt = sim.p["dt"]
    for _ in range(n_steps):
        if kinetics_on:
            if sim.x_refreshed is None or np.max(
                    np.einsum("ij,ij->i", sim.x - sim.x_refreshed, sim.x - sim.x_refreshed)
            ) > (0.5 * skin) ** 2:
                refresh(sim, skin)
            kinetics(sim)
        x = sim.x
        k1 = velocity(sim, x)
        k2 = velocity(sim, x + 0.5 * dt * k1)
        k3 = velocity(sim, x + 0.5 * dt * k2)
        k4 = velocity(sim, x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        sim.step += 1
        x[sim.clamped] = (sim.x_ref + sim.p["speed"] * sim.step * dt
                          * sim.clamp_velocity)[sim.clamped]
        sim.x = x
    return sim
