"""Explicit one-step integrators behind one interface.

Every integrator module exposes ``step(vector_field, t, y, args, dt, k1=None) -> y``
for an ODE ``dy/dt = vector_field(t, y, args)`` on any pytree ``y``, plus its ``ORDER``
and number of force evaluations ``STAGES``. ``k1``, if given, is :math:`f(t_n, y_n)`
evaluated by the caller (the step shares the slot geometry of the kinetics with it).
Pick one by name with :func:`get`.
"""

from types import ModuleType

from . import euler, heun, rk4

INTEGRATORS: dict[str, ModuleType] = {"euler": euler, "heun": heun, "rk4": rk4}


def get(name: str) -> ModuleType:
    """Return the integrator module called ``name`` (one of ``INTEGRATORS``)."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(
            f"integrator must be one of {sorted(INTEGRATORS)}, got {name!r}"
        ) from None


__all__ = ["INTEGRATORS", "get", "euler", "heun", "rk4"]
