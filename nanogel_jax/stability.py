r"""The largest stable time step of each integrator on the network.

A gel unit's twelve intra springs at rest have a Hessian whose largest eigenvalue is
:math:`\lambda_\text{max} = 12.81\,\kappa` (:func:`hexagon_stiffest_rate`); under
overdamped dynamics the fastest mode decays at :math:`\mu\lambda_\text{max}`, and the
inter-unit bonds only raise it. An explicit integrator whose real-axis stability limit is
``c`` (``integrators.<name>.STABILITY``: 2 for Euler and Heun, 2.785 for RK4) therefore
diverges on every sample once

.. math:: \Delta t \ge \frac{c}{12.81\,\mu\kappa}

(:func:`dt_limit`: 0.156 for Euler, 0.217 for RK4 at :math:`\mu = \kappa = 1`).
"""

from __future__ import annotations

import functools

import numpy as np

from . import integrators


@functools.cache
def hexagon_stiffest_rate() -> float:
    """Largest eigenvalue of the Hessian of one gel unit's 12 intra springs at rest, in
    units of kappa (12.81)."""
    from .lattice import unit_offsets
    from .params import LSM_A

    x = unit_offsets()
    springs = [(0, k) for k in range(1, 7)] + [(k, k % 6 + 1) for k in range(1, 7)]
    h = np.zeros((14, 14))
    for i, j in springs:
        d = x[j] - x[i]
        r = float(np.linalg.norm(d))
        n = np.outer(d, d) / r**2
        # U = (r^2 + a/r)/2: radial stiffness U'' = 1 + a/r^3, transverse U'/r = 1 - a/(2r^3)
        k = (1 + LSM_A / r**3) * n + (1 - 0.5 * LSM_A / r**3) * (np.eye(2) - n)
        for a, b, sign in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            h[2 * a:2 * a + 2, 2 * b:2 * b + 2] += sign * k
    return float(np.linalg.eigvalsh(h)[-1])


def dt_limit(integrator: str, kappa: float, mobility: float) -> float:
    """The dt beyond which ``integrator`` diverges on the intra-unit springs alone."""
    return integrators.get(integrator).STABILITY / (float(mobility) * float(kappa) *
                                                    hexagon_stiffest_rate())


def describe_limit(integrator: str, kappa: float, mobility: float,
                   options: bool = False) -> str:
    """The limit in words: its value and the formula it comes from (``options``: name
    kappa and mobility as the command line's options)."""
    c = integrators.get(integrator).STABILITY
    k, m = ("--kappa ", "--mobility ") if options else ("kappa = ", "mobility = ")
    return (f"the stability limit of the {integrator} integrator, "
            f"{dt_limit(integrator, kappa, mobility):.4g} at {k}{float(kappa):g} and "
            f"{m}{float(mobility):g} (dt < {c:.4g} / ({hexagon_stiffest_rate():.4g} "
            "mobility kappa))")


def check_dt(integrator: str, dt, kappa, mobility) -> None:
    """Raise ``ValueError`` if a concrete ``dt`` (or any member of a batch of them) is at
    or beyond :func:`dt_limit` for its ``kappa`` and ``mobility``."""
    dt, kappa, mobility = (np.asarray(x, float) for x in (dt, kappa, mobility))
    dt, kappa, mobility = np.broadcast_arrays(dt, kappa, mobility)
    for d, k, m in zip(dt.ravel(), kappa.ravel(), mobility.ravel(), strict=True):
        if not d < dt_limit(integrator, k, m):
            raise ValueError(f"dt = {d:g} is beyond {describe_limit(integrator, k, m)}; "
                             "the run would diverge")
