r"""LSM pair potential, broken-bond repulsion, and the forces of the whole network.

Pair potential of every spring (docs/model.md s.1), with :math:`a = 2\Delta^3`:

.. math:: U(r) = \frac{\kappa_b}{2}\left(r^2 + \frac{a}{r}\right),\qquad
          F(r) = -\frac{dU}{dr} = -\kappa_b\left(r - \frac{a}{2r^2}\right)

minimal at :math:`r = \Delta`; :math:`F < 0` pulls (tension). A broken inter-unit
bond keeps only the repulsion :math:`U_{rep} = \kappa_b a / (2r)` inside the cut-off
:math:`r_c`. The cut-off applies to the whole inter-unit potential: a connected bond
stretched past :math:`r_c` exerts no force (and the kinetics counts it broken).
Energies are continued as constants past :math:`r_c`, so they are continuous; the
forces jump there.

Layout (the design that makes this fast, batched or not): intra springs are dense
per-unit arrays (6 spokes and 6 ring edges of ``(units, 7, 2)`` positions, shifts
instead of gathers); inter-unit slots compute one force each and every perimeter node
sums its ``M`` incident slots by a gather. There is no scatter-add anywhere.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .lattice import N_PERIM
from .params import LSM_A, Params
from .state import BondTable


def lsm_energy(r, kappa_b):
    r""":math:`U(r) = \tfrac{\kappa_b}{2}(r^2 + a/r)`."""
    return 0.5 * kappa_b * (r * r + LSM_A / r)


def lsm_force(r, kappa_b):
    r""":math:`F(r) = -\kappa_b (r - a/(2r^2))` (negative: tension)."""
    return -kappa_b * (r - 0.5 * LSM_A / (r * r))


def repulsion_energy(r, kappa_b):
    r""":math:`U_{rep}(r) = \kappa_b a / (2r)`."""
    return 0.5 * kappa_b * LSM_A / r


def repulsion_force(r, kappa_b):
    r""":math:`F_{rep}(r) = \kappa_b a / (2r^2)` (positive: pushes apart)."""
    return 0.5 * kappa_b * LSM_A / (r * r)


def _length(dx, dy):
    r""":math:`\sqrt{dx^2 + dy^2}`, guarded so that r = 0 gives 0 with finite gradients."""
    r2 = dx * dx + dy * dy
    return jnp.where(r2 > 0, jnp.sqrt(jnp.where(r2 > 0, r2, 1.0)), 0.0)


def _norm(d):
    """Length of vectors ``d[..., 2]`` (guarded at zero)."""
    return _length(d[..., 0], d[..., 1])


def intra_vectors(positions):
    """Spoke vectors (centre -> perimeter k) and ring vectors (k -> k+1), ``(U, 6, 2)`` each."""
    centre = positions[:, :1, :]
    perim = positions[:, 1:, :]
    return perim - centre, jnp.roll(perim, -1, axis=1) - perim


def intra_energy(positions, params: Params):
    """Energy of the 12 unbreakable springs of every unit (stiffness ``kappa``)."""
    spoke, ring = intra_vectors(positions)
    return jnp.sum(lsm_energy(_norm(spoke), params.kappa)) + jnp.sum(
        lsm_energy(_norm(ring), params.kappa)
    )


def intra_forces(positions, params: Params):
    r"""Forces of the intra springs on every node, ``(U, 7, 2)``.

    Spoke to perimeter node k: :math:`F(r)\hat d`; the centre takes minus their sum.
    Ring edge k -> k+1 acts with :math:`+F\hat e` on k+1 and :math:`-F\hat e` on k.
    """
    spoke, ring = intra_vectors(positions)
    rs, rr = _norm(spoke), _norm(ring)
    fs = (lsm_force(rs, params.kappa) / rs)[..., None] * spoke
    fr = (lsm_force(rr, params.kappa) / rr)[..., None] * ring
    f_perim = fs + jnp.roll(fr, 1, axis=1) - fr
    # Six explicit adds, not a reduction: a batched (vmapped) reduce over this axis is
    # compiled to a separate library kernel on the CPU, 10 us per sample (NOTES.md 9).
    f_centre = -sum(fs[:, k : k + 1] for k in range(N_PERIM))
    return jnp.concatenate([f_centre, f_perim], axis=1)


_GATHER_1D = jax.lax.GatherDimensionNumbers(offset_dims=(), collapsed_slice_dims=(0,),
                                            start_index_map=(0,))


def _gather(values, index):
    """``values[index]`` as one XLA gather of in-range indices: no clamp and no wrap of
    negative indices (``jnp`` indexing adds both, and XLA fuses that index arithmetic
    into every gather that reads the indices)."""
    return jax.lax.gather(values, index[..., None], _GATHER_1D, (1,),
                          mode=jax.lax.GatherScatterMode.PROMISE_IN_BOUNDS)


@jax.custom_batching.custom_vmap
def _take(values, index):
    return _gather(values, index)


@_take.def_vmap
def _take_batched(axis_size, in_batched, values, index):
    """A batch of 1-D gathers as one 1-D gather at ``index + b n`` of the flattened values.

    ``vmap``'s own rule turns them into a gather with (batch, element) index pairs, built
    by a kernel of its own for every index array of every step (NOTES.md 10).
    """
    values_batched, index_batched = in_batched
    if not values_batched:
        return _take(values, index), index_batched
    if not index_batched:
        index = jnp.broadcast_to(index, (axis_size, *index.shape))
    n = values.shape[1]
    offset = jnp.arange(axis_size, dtype=index.dtype) * n
    return _take(values.reshape(-1), index + offset.reshape((-1,) + (1,) * (index.ndim - 1))), True


@jax.custom_jvp
def take(values, index):
    """``values[index]`` for a 1-D array and in-range indices (a fusable 1-D gather, also
    under ``vmap``)."""
    return _take(values, index)


@take.defjvp
def _take_jvp(primals, tangents):
    values, index = primals
    return take(values, index), _gather(tangents[0], index)  # linear: transposes to a scatter


def take_padded(values, index, fill=0):
    """``values`` extended by one ``fill`` entry, at ``index`` (which may hold
    ``len(values)``, the fill: the empty entries of a list)."""
    return take(jnp.concatenate([values, jnp.full(1, fill, values.dtype)]), index)


def perimeter_components(positions):
    """x and y of the perimeter nodes as flat ``(Np,)`` arrays (component-wise gathers
    from 1-D arrays fuse on the CPU; row gathers of ``(N, 2)`` do not)."""
    perim = positions[:, 1:, :]
    return perim[..., 0].reshape(-1), perim[..., 1].reshape(-1)


def slot_components(positions, bonds: BondTable):
    """Displacement components ``dx, dy`` of ``x_j - x_i`` and distance ``r``, each ``(C,)``."""
    px, py = perimeter_components(positions)
    dx = take(px, bonds.j) - take(px, bonds.i)
    dy = take(py, bonds.j) - take(py, bonds.i)
    return dx, dy, _length(dx, dy)


def slot_vectors(positions, bonds: BondTable):
    """Displacement ``x_j - x_i`` ``(C, 2)`` and distance ``(C,)`` of every slot pair."""
    dx, dy, r = slot_components(positions, bonds)
    return jnp.stack([dx, dy], axis=-1), r


def gather_incident(per_slot, bonds: BondTable):
    r"""Per-node sum :math:`\sum_m s_m v_{c(m)}` of a per-slot quantity ``(C,)`` -> ``(Np,)``.

    Unrolled over the ``M`` incident entries: ``M`` 1-D gathers that fuse (a 2-D gather
    or a scatter-add is several times slower on the CPU, batched or not).
    """
    padded = jnp.concatenate([per_slot, jnp.zeros(1, per_slot.dtype)])
    total = 0.0
    for m in range(bonds.incident_capacity):
        total = total + bonds.incident_sign[m] * take(padded, bonds.incident[m])
    return total


def _repels(bonds: BondTable, excluded_volume: bool):
    """Which non-connected slots repel: once-bonded pairs, or all pairs with excluded volume."""
    return bonds.occupied if excluded_volume else bonds.occupied & bonds.bonded


def slot_force(r, bonds: BondTable, params: Params, excluded_volume: bool = False):
    r"""Force along the pair axis on the ``j`` end of every slot, ``(C,)``.

    .. math:: g = [r < r_c]\,\bigl(w F(r) + (1 - w)\,h\,F_{rep}(r)\bigr)

    with weight :math:`w` and :math:`h = 1` for pairs that repel when not connected.
    Empty slots and r = 0 give 0 without NaN gradients (jax-md issue 258).
    """
    live = bonds.occupied & (r > 0) & (r < params.r_cut)
    rs = jnp.where(live, r, 1.0)
    w = bonds.weight * bonds.occupied
    h = _repels(bonds, excluded_volume)
    g = w * lsm_force(rs, params.kappa_inter) + (1.0 - w) * h * repulsion_force(
        rs, params.kappa_inter
    )
    return jnp.where(live, g, 0.0)


def slot_energy(r, bonds: BondTable, params: Params, excluded_volume: bool = False):
    """Energy of every slot, continued as a constant past ``r_cut`` (so it is continuous)."""
    live = bonds.occupied & (r > 0)
    rs = jnp.where(live, jnp.minimum(r, params.r_cut), 1.0)
    w = bonds.weight * bonds.occupied
    h = _repels(bonds, excluded_volume)
    e = w * lsm_energy(rs, params.kappa_inter) + (1.0 - w) * h * repulsion_energy(
        rs, params.kappa_inter
    )
    return jnp.where(live, e, 0.0)


def inter_forces(positions, bonds: BondTable, params: Params, excluded_volume: bool = False,
                 geometry=None):
    r"""Forces of the inter-unit slots on the perimeter nodes, ``(U, 6, 2)``.

    Each node sums its incident slots: :math:`\sum_m s_m\, g_m\, \hat d_m`
    (:math:`s = +1` on the j end, -1 on the i end): a gather, no scatter.
    ``geometry`` is ``slot_components(positions, bonds)`` when the caller has it already.
    """
    dx, dy, r = slot_components(positions, bonds) if geometry is None else geometry
    g = slot_force(r, bonds, params, excluded_volume)
    g_over_r = g / jnp.where(r > 0, r, 1.0)
    fx = gather_incident(g_over_r * dx, bonds)
    fy = gather_incident(g_over_r * dy, bonds)
    return jnp.stack([fx, fy], axis=-1).reshape(positions.shape[0], N_PERIM, 2)


def network_forces(positions, bonds: BondTable, params: Params, excluded_volume: bool = False,
                   geometry=None):
    """Total internal force on every node, ``(U, 7, 2)``: intra springs plus inter slots."""
    f_inter = inter_forces(positions, bonds, params, excluded_volume, geometry)
    return intra_forces(positions, params) + jnp.pad(f_inter, ((0, 0), (1, 0), (0, 0)))


def network_energy(positions, bonds: BondTable, params: Params, excluded_volume: bool = False):
    """Total internal energy: intra springs plus inter slots (each pair once)."""
    _, r = slot_vectors(positions, bonds)
    return intra_energy(positions, params) + jnp.sum(
        slot_energy(r, bonds, params, excluded_volume)
    )
