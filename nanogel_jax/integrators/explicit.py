r"""The start every explicit Runge-Kutta step here shares: the stage
:math:`k_1 = f(t_n, y_n)`, evaluated by :func:`init` before the step's other stages.

A caller that already holds part of :math:`f(t_n, y_n)` (the network step shares the
slot geometry of its kinetics with the motion) hands :func:`init` a vector field
specialised to the start of the step; the other stages use the plain one.
"""


def init(vector_field, t, y, args):
    """The integrator state a step starts from: :math:`k_1 = f(t_n, y_n)`."""
    return vector_field(t, y, args)
