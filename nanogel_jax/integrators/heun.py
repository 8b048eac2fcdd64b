r"""Heun's method (explicit trapezoid, RK2), order 2.

.. math::
    k_1 = f(t_n, y_n),\quad k_2 = f(t_n + \Delta t, y_n + \Delta t\, k_1),\quad
    y_{n+1} = y_n + \tfrac{\Delta t}{2}(k_1 + k_2)
"""

import jax

from .explicit import init
from .summation import advance

ORDER = 2
STAGES = 2
# Real-axis stability limit: a mode decaying at rate lambda stays bounded while
# dt * lambda <= STABILITY (|1 + z + z^2/2| <= 1 for z = -dt lambda).
STABILITY = 2.0


def increment(vector_field, t, y, args, dt, k1):
    r"""The increment :math:`\tfrac{\Delta t}{2}(k_1 + k_2)` of one Heun step of
    ``dy/dt = vector_field(t, y, args)`` (``y`` any pytree).

    ``k1``: :math:`f(t_n, y_n)`, the state of :func:`init`.
    """
    predictor = jax.tree_util.tree_map(lambda y_, k: y_ + dt * k, y, k1)  # Euler's step
    k2 = vector_field(t + dt, predictor, args)
    return jax.tree_util.tree_map(lambda a, b: 0.5 * dt * (a + b), k1, k2)


def step(vector_field, t, y, args, dt, k1):
    """One Heun step: :math:`y_n` plus its :func:`increment`."""
    return advance(y, increment(vector_field, t, y, args, dt, k1))


__all__ = ["ORDER", "STABILITY", "STAGES", "increment", "init", "step"]
