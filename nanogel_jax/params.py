r"""Traced parameters: every number a user may tune, differentiate or sweep.

:class:`Params` is a pytree whose leaves are all traced, so ``jax.grad`` reaches each
of them and changing a value between calls of a compiled run never recompiles.
Units (docs/model.md): length :math:`\Delta` (the equilibrium node distance, so
:math:`a = 2\Delta^3 = 2`), stiffness :math:`\kappa`, mobility :math:`\mu`, time
:math:`\tau = 1/(\mu\kappa)`; energies in :math:`\kappa\Delta^2`; stresses in
:math:`\kappa` (force per length in 2-D).

Defaults and where they come from
---------------------------------
=====================  =========  ==========================================================
field                  default    provenance
=====================  =========  ==========================================================
kappa                  1.0        unit of stiffness (intra-unit springs)
kappa_inter            1/6        docs/model.md s.1: inter-unit springs six times weaker
r_cut                  2.0        docs/model.md s.1: cut-off :math:`r_c = 2\Delta`
r0                     0.2        docs/model.md s.2: Bell activation length :math:`0.2\Delta`
U0_labile              100        docs/model.md s.2: barrier in units of kT
U0_stable              140        docs/model.md s.2: barrier in units of kT
kT                     2.8e-4     open point; mid-window of the trial calibration
                                  (2.5e-4..3.1e-4 :math:`\kappa\Delta^2`), see docs
mass                   1.0        docs/model.md s.2: :math:`\nu_t = \sqrt{\kappa_t/m}`, m = 1
reform_labile          1.0        open point: labile reform prefactor
                                  :math:`K_{f0,l} = 1.0\,\nu_l` (in units of :math:`\nu_l`)
reform_stable          0.0        open point: stable bonds do not reform
                                  (:math:`K_{f0,s} = 0`, in units of :math:`\nu_s`)
mobility               1.0        unit of mobility :math:`\mu`
dt                     0.01       docs/model.md s.1: :math:`\Delta t = 10^{-2}\tau`
P                      0.8        stable fraction assigned at preparation
stress                 0.0        applied tensile stress :math:`\sigma/\kappa` (creep scene)
speed                  0.0        speed V of the moving clamp in :math:`d/\tau`,
                                  :math:`d = 2\Delta`; set by the stretch scene from
                                  its configuration (``Stretch.speed``)
=====================  =========  ==========================================================
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .parameters import DEFAULTS, RANGES, describe_range

# Length unit Delta = 1, so the LSM constant a = 2 Delta^3 (minimum of U at r = Delta).
LSM_A = 2.0


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Params:
    """Every tunable number of the network model (a pytree; all leaves traced).

    See the module docstring for units, defaults and their provenance; defaults and
    allowed ranges live in ``parameters.py`` (no JAX there: the command line reads it).
    """

    kappa: Any = DEFAULTS["kappa"]
    kappa_inter: Any = DEFAULTS["kappa_inter"]
    r_cut: Any = DEFAULTS["r_cut"]
    r0: Any = DEFAULTS["r0"]
    U0_labile: Any = DEFAULTS["U0_labile"]
    U0_stable: Any = DEFAULTS["U0_stable"]
    kT: Any = DEFAULTS["kT"]
    mass: Any = DEFAULTS["mass"]
    reform_labile: Any = DEFAULTS["reform_labile"]
    reform_stable: Any = DEFAULTS["reform_stable"]
    mobility: Any = DEFAULTS["mobility"]
    dt: Any = DEFAULTS["dt"]
    P: Any = DEFAULTS["P"]
    stress: Any = DEFAULTS["stress"]
    speed: Any = DEFAULTS["speed"]

    def replace(self, **changes: Any) -> Params:
        """A copy with ``changes`` applied (unknown names raise ``TypeError``)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(
                f"unknown parameter(s) {sorted(unknown)}; Params fields are "
                f"{[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **changes)

    def astype(self, dtype: Any) -> Params:
        """All leaves as arrays of ``dtype`` (e.g. ``jnp.float64`` with x64 enabled)."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def to_dict(self) -> dict[str, float]:
        """Plain floats (for result files); leaves must be concrete scalars."""
        return {f.name: float(np.asarray(getattr(self, f.name))) for f in dataclasses.fields(self)}

    @property
    def nu_inter(self):
        r"""Attempt frequency :math:`\nu = \sqrt{\kappa_{inter}/m}` (both bond types)."""
        return jnp.sqrt(self.kappa_inter / self.mass)


def validate(params: Params, *, batch: int | None = None) -> Params:
    """Check every concrete leaf of ``params`` against its allowed range.

    Raises ``TypeError`` for a non-numeric leaf or one of the wrong shape and
    ``ValueError`` naming the field, the member and its allowed range otherwise. With
    ``batch = B`` (the parameters of a batched run) a leaf may also be a vector of ``B``
    members, each checked (``P[1] = 1.5``). Traced leaves (inside ``jit``) are skipped:
    validation happens at the public entry points, before compilation.
    """
    if not isinstance(params, Params):
        raise TypeError(f"params must be a nanogel_jax.Params, got {type(params).__name__}")
    for name, (lo, hi, lo_in, hi_in) in RANGES.items():
        value = getattr(params, name)
        if isinstance(value, jax.core.Tracer):
            continue
        try:
            if value is None or isinstance(value, (str, bytes)):  # float("0.5") would pass
                raise TypeError
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"parameter {name} must be a real number, got {value!r}") from None
        if arr.ndim != 0 and (batch is None or arr.shape != (batch,)):
            wanted = "a scalar" if batch is None else f"a scalar or a vector of {batch} members"
            raise TypeError(f"parameter {name} must be {wanted}, got shape {arr.shape}")
        for i, x in enumerate(arr.reshape(-1).tolist()):
            ok = np.isfinite(x)
            ok = ok and (x > lo or (lo_in and x == lo)) and (x < hi or (hi_in and x == hi))
            if not ok:
                where = f"{name}[{i}]" if arr.ndim else name
                raise ValueError(
                    f"parameter {where} = {x!r} is outside its allowed range "
                    f"{describe_range(lo, hi, lo_in, hi_in)}"
                )
    return params
