r"""Tunable numbers of the gel lattice spring model (gLSM), a traced pytree.

Units (docs/model.md section 5): length :math:`L_0 = \Delta` (the element edge),
time :math:`T_0 = (\rho_0 \Delta^2 / c_0)^{1/2}`, force :math:`c_0 \Delta H_0`
scaled as below. docs/model.md fixes the ratios :math:`K/c_0 = 4`,
:math:`c_0^*/c_0 = 1`, :math:`\tau_R = 0.1\,T_0`, :math:`\lambda_\perp = 1` and the
load magnitude 10, but not the stress scale that the load is measured against.
Default: :math:`c_0 = \rho_0 = 100` (so :math:`T_0 = 1`), for which a nodal shear
force 10 on one element gives a relaxed shear strain 0.2, the size of the
relaxation test strain :math:`\varepsilon_{sh} = 0.207` of docs/model.md.

``zeta`` is not in docs/model.md (its equation of motion is undamped): a nodal friction
rate, default 0, that users may raise to resolve creep without inertial ringing.
"""

from __future__ import annotations

import dataclasses
import math
from numbers import Real

import jax

from .options import DEFAULTS

# name -> (lower bound, lower bound inclusive?, meaning); every bound is open above.
_RANGES: dict[str, tuple[float, bool, str]] = {
    "c0": (0.0, False, "elastic (rubbery) shear modulus c0"),
    "c0_star": (0.0, True, "relaxing modulus c0* of the memory term"),
    "K": (0.0, True, "bulk modulus K of the log^2 J term"),
    "tau_R": (0.0, False, "relaxation time tau_R"),
    "lambda_perp": (0.0, False, "out-of-plane stretch lambda_perp = H/H0"),
    "rho0": (0.0, False, "mass density rho0"),
    "H0": (0.0, False, "undeformed thickness H0"),
    "zeta": (0.0, True, "nodal friction rate zeta"),
    "load": (-math.inf, False, "load magnitude (nodal force or pressure)"),
    "dt": (0.0, False, "time step dt"),
}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GelParams:
    """Every number a user may tune or differentiate; all fields are traced leaves.

    Attributes:
      c0: elastic shear modulus :math:`c_0` (energy per volume), > 0.
      c0_star: relaxing modulus :math:`c_0^*` of the memory term, >= 0.
      K: bulk modulus of :math:`\\tfrac{K}{2}\\log^2 J`, >= 0.
      tau_R: relaxation time :math:`\\tau_R` of the kernel
        :math:`\\chi = c_0^* e^{-(t-t')/\\tau_R}`, > 0.
      lambda_perp: slit confinement :math:`\\lambda_\\perp = H/H_0`, > 0.
      rho0: mass density :math:`\\rho_0`, > 0 (lumped nodal mass
        :math:`\\rho_0 A_0 H_0/3` per element).
      H0: undeformed thickness, > 0.
      zeta: nodal friction rate (force :math:`-m_n \\zeta \\dot x_n`), >= 0.
      load: magnitude of the scene's load (nodal force, or pressure per unit
        current edge length), any real number.
      dt: integration time step, > 0.
    """

    c0: float = DEFAULTS["c0"]
    c0_star: float = DEFAULTS["c0_star"]
    K: float = DEFAULTS["K"]
    tau_R: float = DEFAULTS["tau_R"]
    lambda_perp: float = DEFAULTS["lambda_perp"]
    rho0: float = DEFAULTS["rho0"]
    H0: float = DEFAULTS["H0"]
    zeta: float = DEFAULTS["zeta"]
    load: float = DEFAULTS["load"]
    dt: float = DEFAULTS["dt"]

    def replace(self, **changes) -> GelParams:
        """A copy with ``changes`` applied (no validation; call :func:`validate`)."""
        return dataclasses.replace(self, **changes)


def validate(params: GelParams) -> GelParams:
    """Check every field before anything compiles; return ``params`` unchanged.

    Raises ``TypeError`` for a field that is not a real scalar and ``ValueError``
    naming the field and its allowed range for one that is out of range or not
    finite. Fields that are traced (inside ``jit``/``vmap``) cannot be checked and
    are passed through.
    """
    if not isinstance(params, GelParams):
        raise TypeError(f"params must be a GelParams, got {type(params).__name__}")
    for name, (low, inclusive, meaning) in _RANGES.items():
        value = getattr(params, name)
        if isinstance(value, jax.core.Tracer):
            continue
        if hasattr(value, "shape") and value.shape != ():
            raise TypeError(f"{name} ({meaning}) must be a scalar, got shape {value.shape}")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise TypeError(
                f"{name} ({meaning}) must be a real number, got {type(value).__name__}"
            ) from None
        if isinstance(value, bool) or not (isinstance(value, Real) or hasattr(value, "dtype")):
            raise TypeError(f"{name} ({meaning}) must be a real number, got {value!r}")
        allowed = f"{'[' if inclusive else '('}{low:g}, inf)"
        ok = math.isfinite(number) and (number >= low if inclusive else number > low)
        if not ok:
            raise ValueError(f"{name} ({meaning}) must lie in {allowed}, got {number!r}")
    return params
