r"""Readings of the publication's units: which stiffness :math:`\kappa` sets time and stress.

The model's units are the length :math:`\Delta`, the intra-unit spring stiffness
:math:`\kappa`, the mobility :math:`\mu` and the time :math:`\tau = 1/(\mu\kappa)`;
stresses are :math:`\sigma/\kappa` and pulling speeds V are in :math:`d/\tau` with
:math:`d = 2\Delta`. The publication leaves open which stiffness its :math:`\tau` and its
stress normalisation use, so a stated number has two readings (:data:`UNITS`):

* ``"intra"`` (the model's own): :math:`\kappa` is the intra-unit stiffness. Every
  conversion is the identity.
* ``"bond"``: :math:`\kappa` is the inter-unit bond stiffness
  :math:`\kappa_{bond} = \kappa_{inter}` (:math:`\kappa/6` by default). With
  :math:`r = \kappa_{inter}/\kappa`,

  .. math::

     \tau_{bond} = \tau / r, \qquad
     V\,[d/\tau] = r\, V\,[d/\tau_{bond}], \qquad
     \sigma/\kappa = r\, \sigma/\kappa_{bond}, \qquad
     t\,[\tau] = t\,[\tau_{bond}] / r,

  so at the default :math:`r = 1/6` a speed of V :math:`d/\tau_{bond}` is V/6
  :math:`d/\tau`, a stress of s :math:`\kappa_{bond}` is s/6 :math:`\kappa`, and a time of
  t :math:`\tau_{bond}` is 6t :math:`\tau`.

``*_to_model`` turns a value stated in a reading into the model's reading,
``*_from_model`` the reverse; ``params`` (a :class:`~nanogel_jax.Params`) supplies
:math:`\kappa` and :math:`\kappa_{inter}`, so the factors follow a changed
``kappa_inter``.
"""

from __future__ import annotations

import functools

UNITS = ("intra", "bond")
# The command line's reading unless told otherwise (--units): the publication's
# (docs/model.md, Units: V in d/tau_bond, sigma/kappa_bond). Python states its numbers
# in the model's own reading, "intra".
DEFAULT_UNITS = "bond"

_LABELS = {
    "intra": {"speed": "d/tau", "stress": "kappa", "time": "tau"},
    "bond": {"speed": "d/tau_bond", "stress": "kappa_bond", "time": "tau_bond"},
}
_TEX = {"d/tau": r"$d/\tau$", "kappa": r"$\kappa$", "tau": r"$\tau$",
        "d/tau_bond": r"$d/\tau_{bond}$", "kappa_bond": r"$\kappa_{bond}$",
        "tau_bond": r"$\tau_{bond}$"}


def validate_units(units: str) -> str:
    """``units`` if it is one of :data:`UNITS`; ``ValueError`` naming them otherwise."""
    if units not in UNITS:
        raise ValueError(f"units must be one of {UNITS}, got {units!r}")
    return units


def bond_ratio(params):
    r""":math:`r = \kappa_{inter}/\kappa`, the factor of the ``"bond"`` reading (> 0)."""
    import jax  # here, not at import: the command line reads UNITS without loading JAX

    r = params.kappa_inter / params.kappa
    if not isinstance(r, jax.core.Tracer) and not r > 0:
        raise ValueError(f"the 'bond' units need kappa_inter / kappa > 0, got {r!r}")
    return r


# model value = stated value * r**power in the "bond" reading
_POWER = {"speed": 1, "stress": 1, "time": -1}


def to_model(quantity: str, value, units: str, params):
    r"""``value`` of ``quantity`` (``"speed"``, ``"stress"``, ``"time"``) stated in the
    reading ``units``, in the model's reading: :math:`V_\tau = r V_{\tau_{bond}}`,
    :math:`\sigma/\kappa = r\,\sigma/\kappa_{bond}`, :math:`t_\tau = t_{\tau_{bond}}/r`
    (the identity, the same object, for ``"intra"``)."""
    if validate_units(units) == "intra":
        return value
    r = bond_ratio(params)
    return value * r if _POWER[quantity] > 0 else value / r


def from_model(quantity: str, value, units: str, params):
    """The inverse of :func:`to_model`: a model value in the reading ``units``."""
    if validate_units(units) == "intra":
        return value
    r = bond_ratio(params)
    return value / r if _POWER[quantity] > 0 else value * r


speed_to_model = functools.partial(to_model, "speed")
speed_from_model = functools.partial(from_model, "speed")
stress_to_model = functools.partial(to_model, "stress")
stress_from_model = functools.partial(from_model, "stress")
time_to_model = functools.partial(to_model, "time")
time_from_model = functools.partial(from_model, "time")


def factors(units: str, params) -> dict[str, float]:
    """The factors ``model value = stated value x factor`` of speed, stress and time."""
    if validate_units(units) == "intra":
        return {"speed": 1.0, "stress": 1.0, "time": 1.0}
    r = float(bond_ratio(params))
    return {"speed": r, "stress": r, "time": 1.0 / r}


def labels(units: str, tex: bool = False) -> dict[str, str]:
    """Unit names of speed, stress and time in the reading (``tex``: matplotlib mathtext),
    e.g. ``{"speed": "d/tau_bond", "stress": "kappa_bond", "time": "tau_bond"}``."""
    names = _LABELS[validate_units(units)]
    return {k: _TEX[v] for k, v in names.items()} if tex else dict(names)


__all__ = ["DEFAULT_UNITS", "UNITS", "bond_ratio", "factors", "from_model", "labels",
           "speed_from_model", "speed_to_model", "stress_from_model", "stress_to_model",
           "time_from_model", "time_to_model", "to_model", "validate_units"]
