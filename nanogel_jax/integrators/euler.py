r"""Explicit (forward) Euler, order 1.

.. math:: y_{n+1} = y_n + \Delta t\, f(t_n, y_n)
"""

import jax

ORDER = 1
STAGES = 1
# Real-axis stability limit: a mode decaying at rate lambda stays bounded while
# dt * lambda <= STABILITY (|1 + z| <= 1 for z = -dt lambda).
STABILITY = 2.0


def step(vector_field, t, y, args, dt, k1=None):
    """One explicit Euler step of ``dy/dt = vector_field(t, y, args)`` (``y`` any pytree).

    ``k1``: :math:`f(t_n, y_n)` if the caller has evaluated it already.
    """
    if k1 is None:
        k1 = vector_field(t, y, args)
    return jax.tree_util.tree_map(lambda y_, k: y_ + dt * k, y, k1)
