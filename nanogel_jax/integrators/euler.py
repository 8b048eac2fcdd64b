r"""Explicit (forward) Euler, order 1.

.. math:: y_{n+1} = y_n + \Delta t\, f(t_n, y_n)
"""

import jax

from .explicit import init
from .summation import advance

ORDER = 1
STAGES = 1
# Real-axis stability limit: a mode decaying at rate lambda stays bounded while
# dt * lambda <= STABILITY (|1 + z| <= 1 for z = -dt lambda).
STABILITY = 2.0


def increment(vector_field, t, y, args, dt, k1):
    r"""The increment :math:`\Delta t\, k_1` of one explicit Euler step of
    ``dy/dt = vector_field(t, y, args)`` (``y`` any pytree).

    ``k1``: :math:`f(t_n, y_n)`, the state of :func:`init`.
    """
    return jax.tree_util.tree_map(lambda k: dt * k, k1)


def step(vector_field, t, y, args, dt, k1):
    """One explicit Euler step: :math:`y_n` plus its :func:`increment`."""
    return advance(y, increment(vector_field, t, y, args, dt, k1))


__all__ = ["ORDER", "STABILITY", "STAGES", "increment", "init", "step"]
