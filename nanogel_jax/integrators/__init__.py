r"""Explicit one-step integrators behind one interface.

Every integrator module exposes a pair for an ODE ``dy/dt = vector_field(t, y, args)``
on any pytree ``y``: ``init(vector_field, t, y, args) -> first``, the integrator state a
step starts from (for these explicit methods the first stage :math:`f(t_n, y_n)`,
``explicit.py``), and ``step(vector_field, t, y, args, dt, first) -> y``, the rest of
the step, which is :math:`y` plus ``increment(vector_field, t, y, args, dt, first)``
(the network step adds the increment with compensated summation in float32,
``summation.py``); plus its ``ORDER``, its number of force evaluations ``STAGES`` and its
real-axis ``STABILITY`` limit c: a mode decaying at rate :math:`\lambda` stays bounded
while :math:`\Delta t\,\lambda \le c`, where the method's stability polynomial
:math:`R(z)`, :math:`y_{n+1} = R(z)\,y_n` for :math:`z = -\Delta t\lambda`, has
:math:`|R(-c)| = 1`. The two calls let a caller evaluate the start with a
vector field of its own (the network step shares the slot geometry of its kinetics
there) while every stage stays the integrator's. Pick one by name with :func:`get`.
"""

from types import ModuleType

from . import euler, heun, rk4, summation

INTEGRATORS: dict[str, ModuleType] = {"euler": euler, "heun": heun, "rk4": rk4}


def get(name: str) -> ModuleType:
    """Return the integrator module called ``name`` (one of ``INTEGRATORS``)."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(
            f"integrator must be one of {sorted(INTEGRATORS)}, got {name!r}"
        ) from None


__all__ = ["INTEGRATORS", "get", "euler", "heun", "rk4", "summation"]
