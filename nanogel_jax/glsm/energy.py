r"""gLSM elastic energy with memory, and nodal forces.

Per element (docs/model.md section 5), with :math:`I_1 = \operatorname{tr} C`,
:math:`J`, the memory metric :math:`\theta_{nm}` and the memory :math:`\varphi` of
:math:`\log J`, and :math:`\operatorname{tr}[C\Theta] = \sum_{nm}\theta_{nm}\,x_n\cdot
x_m + 1` (the out-of-plane stretch cancels in the relative tensor):

``"stress_free"`` (default; the standard compressible neo-Hookean form,
stress-free at :math:`x = X`, :math:`\theta = \Gamma^0`):

.. math::
    U = \tfrac{c_0}{2}(I_1 - 3 - 2\log J) + \tfrac{K}{2}\log^2 J
      + \tfrac{c_0^*}{2}\big(\operatorname{tr}[C\Theta] - 3 - 2(\log J - \varphi)\big)

``"printed"`` (the form as printed in the publication; at rest its stress is
:math:`(c_0 + c_0^*)I`, so an undeformed element feels nodal forces):

.. math::
    U = \tfrac{c_0}{2}(I_1 - 3) + \tfrac{K}{2}\log^2 J
      + \tfrac{c_0^*}{2}\big(\operatorname{tr}[C\Theta] - 3\big)

Total elastic energy :math:`E = \sum_e H_0 A_0^e U^e`; nodal forces
:math:`f_n = -\partial E/\partial x_n` with :math:`\theta, \varphi` held fixed
(state variables, not functions of :math:`x`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .geometry import (
    ReferenceGeometry,
    area_gradient,
    doubled_area,
    first_invariant,
    gather,
    jacobian,
    metric_trace,
    scatter,
)
from .options import DEFAULT_FORM, ENERGY_FORMS
from .params import GelParams


def check_form(form: str) -> str:
    """Return ``form`` if it names an energy form, else raise ``ValueError``."""
    if form not in ENERGY_FORMS:
        raise ValueError(f"energy form must be one of {ENERGY_FORMS}, got {form!r}")
    return form


def energy_density(x_el, theta, phi, geom: ReferenceGeometry, params: GelParams, form: str):
    r"""Energy density :math:`U` per element (module docstring); ``(E, 3, 2) -> (E,)``.

    ``theta`` ``(E, 3, 3)``, ``phi`` ``(E,)``; ``form`` is static.
    """
    p = params
    I1 = first_invariant(x_el, geom.gamma0, p.lambda_perp)
    log_J = jnp.log(jacobian(x_el, geom.two_A0, p.lambda_perp))
    relative_trace = metric_trace(theta, x_el) + 1.0
    bulk = 0.5 * p.K * log_J**2
    if form == "stress_free":
        return (
            0.5 * p.c0 * (I1 - 3.0 - 2.0 * log_J)
            + bulk
            + 0.5 * p.c0_star * (relative_trace - 3.0 - 2.0 * (log_J - phi))
        )
    check_form(form)
    return 0.5 * p.c0 * (I1 - 3.0) + bulk + 0.5 * p.c0_star * (relative_trace - 3.0)


def total_energy(x, theta, phi, geom: ReferenceGeometry, params: GelParams, form: str):
    r"""Total elastic energy :math:`E = \sum_e H_0 A_0^e U^e`; ``x`` ``(N, 2)`` -> scalar."""
    U = energy_density(gather(x, geom), theta, phi, geom, params, form)
    return jnp.sum(params.H0 * 0.5 * geom.two_A0 * U)


def make_forces(form: str = DEFAULT_FORM):
    r"""Build ``forces(x, theta, phi, geom, params) -> (N, 2)``, :math:`f = -\partial E/\partial x`.

    The gradient is taken with respect to ``x`` only (memory held fixed).
    """
    check_form(form)
    grad_x = jax.grad(total_energy, argnums=0)

    def forces(x, theta, phi, geom, params):
        return -grad_x(x, theta, phi, geom, params, form)

    return forces


def explicit_forces(x, theta, phi, geom: ReferenceGeometry, params: GelParams, form: str):
    r"""The same nodal forces from the closed-form gradient (a check on ``jax.grad``).

    With :math:`g_n = \partial \log J/\partial x_n = (e_3\times d_n)/(2a)`:

    .. math::
        \frac{\partial U}{\partial x_n} = c_0\sum_m\Gamma^0_{nm}x_m + c_0^*\sum_m\theta_{nm}x_m
        + \big(K\log J - s\,(c_0 + c_0^*)\big)\, g_n,

    :math:`s = 1` for ``"stress_free"`` and 0 for ``"printed"``;
    :math:`f_n = -\sum_{e\ni n} H_0 A_0^e\, \partial U^e/\partial x_n`. ``(N, 2)``.
    """
    check_form(form)
    p = params
    x_el = gather(x, geom)
    g = area_gradient(x_el) / doubled_area(x_el)[:, None, None]
    log_J = jnp.log(jacobian(x_el, geom.two_A0, p.lambda_perp))
    coeff = p.K * log_J
    if form == "stress_free":
        coeff = coeff - (p.c0 + p.c0_star)
    dU = (
        p.c0 * jnp.einsum("enm,emk->enk", geom.gamma0, x_el)
        + p.c0_star * jnp.einsum("enm,emk->enk", theta, x_el)
        + coeff[:, None, None] * g
    )
    f_el = -(p.H0 * 0.5 * geom.two_A0)[:, None, None] * dU
    return scatter(f_el, geom, x.shape[0])
