r"""Compensated summation of a step's increment onto the positions.

A slow pull moves a node by :math:`|\Delta y| \sim V\,\Delta t` per step, a few units in
the last place of a float32 coordinate (12x15 at :math:`V = 10^{-4}\,d/\tau`,
:math:`\Delta t = 0.01`: increments of :math:`\sim 10^{-6}` on coordinates of
:math:`\sim 10`, whose spacing is :math:`10^{-6}`). Plain
:math:`y_{n+1} = \mathrm{fl}(y_n + \Delta y_n)` rounds every increment to that spacing,
and the rounding errors of a node that keeps moving one way add up: over a slow pull the
float32 positions drift from the exact sum of their increments by more than the
integrator's own error (docs/performance.md, "Float32 positions"). Carrying what each
sum dropped in a residual :math:`r` and adding it to the next increment (Knuth's
TwoSum, exact in round-to-nearest arithmetic),

.. math::
    d = \Delta y_n + r_n,\quad y_{n+1} = \mathrm{fl}(y_n + d),\quad
    b = y_{n+1} - y_n,\quad r_{n+1} = (y_n - (y_{n+1} - b)) + (d - b),

keeps :math:`y_{n+1} + r_{n+1} = y_n + d` exactly: :math:`y + r` is the sum of the
increments, each to its own float32 precision (a relative :math:`6\times10^{-8}` of the
distance moved, however many steps), and :math:`y` stays within half a spacing of it.
The forces see :math:`y` alone; :math:`r` is the part of the position below its
float32 spacing.
"""

import jax


def advance(y, dy):
    r""":math:`y + \Delta y` over a pytree (the plain sum)."""
    return jax.tree_util.tree_map(lambda a, b: a + b, y, dy)


def compensated_advance(y, residual, dy):
    r"""``(y_next, residual_next)``: :math:`y + \Delta y + r` by TwoSum (see the module
    docstring), for pytrees ``y``, ``residual`` and ``dy`` of one structure."""
    def two_sum(a, r, inc):
        d = inc + r
        s = a + d
        b = s - a
        return s, (a - (s - b)) + (d - b)

    pairs = jax.tree_util.tree_map(two_sum, y, residual, dy)
    outer = jax.tree_util.tree_structure(y)
    return jax.tree_util.tree_transpose(outer, jax.tree_util.tree_structure((0, 0)), pairs)


__all__ = ["advance", "compensated_advance"]
