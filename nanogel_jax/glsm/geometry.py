r"""Triangular-element geometry of the gLSM, vectorised over elements.

Each element holds three nodes :math:`x_1, x_2, x_3` (counter-clockwise); edge
:math:`n` is the one opposite node :math:`n`,

.. math:: d_1 = x_3 - x_2,\quad d_2 = x_1 - x_3,\quad d_3 = x_2 - x_1,

and :math:`2a = e_3\cdot(d_1 \times d_2)` is the doubled signed area. Upper-case
:math:`D_n, A_0` are the undeformed values (docs/model.md section 5). Shapes use
``E`` elements and ``N`` nodes; per-element node arrays are ``(..., 3, 2)``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np


def edge_vectors(x_el):
    r"""Edge vectors :math:`d_n = x_{n+2} - x_{n+1}` (indices mod 3); ``(..., 3, 2)``."""
    return jnp.roll(x_el, -2, axis=-2) - jnp.roll(x_el, -1, axis=-2)


def cross2(a, b):
    r""":math:`e_3\cdot(a\times b) = a_x b_y - a_y b_x` over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def doubled_area(x_el):
    r"""Doubled signed area :math:`2a = e_3\cdot(d_1\times d_2)`; ``(..., 3, 2) -> (...)``."""
    d = edge_vectors(x_el)
    return cross2(d[..., 0, :], d[..., 1, :])


def area_gradient(x_el):
    r""":math:`\partial(2a)/\partial x_n = e_3 \times d_n = (-d_{n,y}, d_{n,x})`;
    ``(..., 3, 2)``."""
    d = edge_vectors(x_el)
    return jnp.stack([-d[..., 1], d[..., 0]], axis=-1)


def gamma(x_el):
    r"""Current metric :math:`\Gamma_{nm} = d_n\cdot d_m / (2a)^2`; ``(..., 3, 2) -> (..., 3, 3)``.

    With :math:`x = X` this is :math:`\Gamma^0_{nm} = D_n\cdot D_m/(2A_0)^2`, and
    :math:`\sum_{nm}\Gamma_{nm}(t')\,x_n(t)\cdot x_m(t) = \operatorname{tr}[C(t)C^{-1}(t')]`
    (in-plane part). Rows sum to zero since :math:`\sum_n d_n = 0`.
    """
    d = edge_vectors(x_el)
    two_a = cross2(d[..., 0, :], d[..., 1, :])
    return jnp.einsum("...nk,...mk->...nm", d, d) / (two_a**2)[..., None, None]


def metric_trace(metric, x_el):
    r""":math:`\sum_{nm} M_{nm}\, x_n\cdot x_m` for a per-element metric ``(..., 3, 3)``;
    ``(...)``."""
    return jnp.einsum("...nm,...nk,...mk->...", metric, x_el, x_el)


def first_invariant(x_el, gamma0, lambda_perp):
    r""":math:`I_1 = \sum_{nm}\Gamma^0_{nm}\, x_n\cdot x_m + \lambda_\perp^2
    = \operatorname{tr} C`; ``(...)``."""
    return metric_trace(gamma0, x_el) + lambda_perp**2


def jacobian(x_el, two_A0, lambda_perp):
    r""":math:`J = \lambda_\perp\, e_3\cdot(d_1\times d_2)/(2A_0)`;
    ``(..., 3, 2), (...) -> (...)``."""
    return lambda_perp * doubled_area(x_el) / two_A0


def deformation_gradient(x_el, X_el):
    r"""In-plane :math:`F = \sum_n x_n \otimes \nabla_X N_n`,
    :math:`\nabla_X N_n = (e_3\times D_n)/(2A_0)`.

    ``(..., 3, 2), (..., 3, 2) -> (..., 2, 2)`` with ``F[..., i, j] = dx_i/dX_j``.
    """
    grad_N = area_gradient(X_el) / doubled_area(X_el)[..., None, None]
    return jnp.einsum("...ni,...nj->...ij", x_el, grad_N)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ReferenceGeometry:
    """Undeformed per-element quantities (arrays, traced as constants).

    Attributes:
      elements: node indices of each element, counter-clockwise, ``(E, 3)`` int.
      X_el: undeformed node positions per element, ``(E, 3, 2)``.
      two_A0: doubled undeformed areas :math:`2A_0`, ``(E,)``.
      gamma0: :math:`\\Gamma^0_{nm}`, ``(E, 3, 3)``.
      nodal_area: lumped area :math:`\\sum_{e \\ni n} A_0^e/3` per node, ``(N,)``
        (nodal mass = :math:`\\rho_0 H_0` times this).
    """

    elements: jax.Array
    X_el: jax.Array
    two_A0: jax.Array
    gamma0: jax.Array
    nodal_area: jax.Array


def gather(x, geom: ReferenceGeometry):
    """Per-element node positions ``(E, 3, 2)`` from nodal ``x`` ``(N, 2)``."""
    return x[geom.elements]


def scatter(f_el, geom: ReferenceGeometry, n_nodes: int):
    """Sum per-element nodal vectors ``(E, 3, 2)`` onto the nodes: ``(N, 2)``."""
    return jnp.zeros((n_nodes, 2), f_el.dtype).at[geom.elements].add(f_el)


def check_mesh(X, elements) -> tuple[np.ndarray, np.ndarray]:
    """Validate a mesh (host side): ``X`` ``(N, 2)`` floats, ``elements`` ``(E, 3)`` ints.

    Raises ``TypeError``/``ValueError`` naming the argument for wrong dtypes, shapes,
    node indices out of range, or elements that are not counter-clockwise with
    positive area.
    """
    X = np.asarray(X)
    elements = np.asarray(elements)
    if X.dtype.kind not in "fiu":
        raise TypeError(f"X (node positions) must be real numbers, got dtype {X.dtype}")
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 3:
        raise ValueError(f"X (node positions) must have shape (N >= 3, 2), got {X.shape}")
    if elements.dtype.kind not in "iu":
        raise TypeError(f"elements must be integer node indices, got dtype {elements.dtype}")
    if elements.ndim != 2 or elements.shape[1] != 3 or elements.shape[0] < 1:
        raise ValueError(f"elements must have shape (E >= 1, 3), got {elements.shape}")
    if elements.min() < 0 or elements.max() >= X.shape[0]:
        raise ValueError(f"elements must index nodes 0..{X.shape[0] - 1}")
    X_el = X[elements].astype(np.float64)
    d = np.roll(X_el, -2, axis=1) - np.roll(X_el, -1, axis=1)
    two_A0 = d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]
    bad = np.flatnonzero(~(two_A0 > 0))
    if bad.size:
        raise ValueError(
            f"elements {bad.tolist()} have non-positive area; list nodes counter-clockwise"
        )
    return X.astype(np.float64), elements.astype(np.int32)


def reference_geometry(X, elements, dtype=None) -> ReferenceGeometry:
    """Undeformed geometry of the mesh ``X`` ``(N, 2)``, ``elements`` ``(E, 3)`` (checked)."""
    X, elements = check_mesh(X, elements)
    X_el = X[elements]
    d = np.roll(X_el, -2, axis=1) - np.roll(X_el, -1, axis=1)
    two_A0 = d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]
    gamma0 = np.einsum("enk,emk->enm", d, d) / (two_A0**2)[:, None, None]
    nodal_area = np.zeros(X.shape[0])
    np.add.at(nodal_area, elements, np.repeat(two_A0[:, None] / 6.0, 3, axis=1))
    dtype = dtype or jnp.zeros(()).dtype
    return ReferenceGeometry(
        elements=jnp.asarray(elements),
        X_el=jnp.asarray(X_el, dtype),
        two_A0=jnp.asarray(two_A0, dtype),
        gamma0=jnp.asarray(gamma0, dtype),
        nodal_area=jnp.asarray(nodal_area, dtype),
    )
