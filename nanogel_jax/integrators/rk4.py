r"""Classical fourth-order Runge-Kutta, order 4 (the default integrator).

.. math::
    k_1 = f(t_n, y_n),\; k_2 = f(t_n + \tfrac{\Delta t}{2}, y_n + \tfrac{\Delta t}{2} k_1),\;
    k_3 = f(t_n + \tfrac{\Delta t}{2}, y_n + \tfrac{\Delta t}{2} k_2),\;
    k_4 = f(t_n + \Delta t, y_n + \Delta t\, k_3)

.. math:: y_{n+1} = y_n + \tfrac{\Delta t}{6}(k_1 + 2k_2 + 2k_3 + k_4)
"""

import jax

from .explicit import init
from .summation import advance

ORDER = 4
STAGES = 4
# Real-axis stability limit: a mode decaying at rate lambda stays bounded while
# dt * lambda <= STABILITY (|1 + z + z^2/2 + z^3/6 + z^4/24| <= 1 for z = -dt lambda).
STABILITY = 2.785293563405282


def increment(vector_field, t, y, args, dt, k1):
    r"""The increment :math:`y_{n+1} - y_n = \tfrac{\Delta t}{6}(k_1 + 2k_2 + 2k_3 + k_4)`
    of one RK4 step of ``dy/dt = vector_field(t, y, args)`` (``y`` any pytree).

    ``k1``: :math:`f(t_n, y_n)`, the state of :func:`init`.
    """
    tm = jax.tree_util.tree_map
    half = 0.5 * dt
    k2 = vector_field(t + half, tm(lambda y_, k: y_ + half * k, y, k1), args)
    k3 = vector_field(t + half, tm(lambda y_, k: y_ + half * k, y, k2), args)
    k4 = vector_field(t + dt, tm(lambda y_, k: y_ + dt * k, y, k3), args)
    return tm(lambda a, b, c, d: (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d), k1, k2, k3, k4)


def step(vector_field, t, y, args, dt, k1):
    """One RK4 step: :math:`y_n` plus its :func:`increment`."""
    return advance(y, increment(vector_field, t, y, args, dt, k1))


__all__ = ["ORDER", "STABILITY", "STAGES", "increment", "init", "step"]
