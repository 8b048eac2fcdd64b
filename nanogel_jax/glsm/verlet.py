r"""Velocity Verlet for the nodes, exact exponential relaxation for the memory (order 2).

Strang splitting of the gLSM equations into the memory flow at fixed positions,
solved exactly,

.. math:: \theta(t+h) = \Gamma(x) + (\theta(t) - \Gamma(x))\,e^{-h/\tau_R},\qquad
          \varphi(t+h) = \log J(x) + (\varphi(t) - \log J(x))\,e^{-h/\tau_R},

and the mechanical flow at fixed memory, advanced by velocity Verlet
(kick-drift-kick). One step: memory :math:`\Delta t/2`, Verlet :math:`\Delta t`,
memory :math:`\Delta t/2`. The memory half-steps are unconditionally stable, so
the step is limited only by the fastest elastic mode (:math:`\omega\Delta t < 2`),
however small :math:`\tau_R` is. It is specific to second-order dynamics with
memory, hence its own signature (not the shared ``integrators`` interface).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

ORDER = 2
STAGES = 2


def relax_memory(y, memory_target, params, h):
    """Exact memory relaxation over ``h`` with positions held; returns a new state."""
    gamma, log_J = memory_target(y.x, params)
    decay = jnp.exp(-h / params.tau_R)
    return dataclasses.replace(
        y,
        theta=gamma + (y.theta - gamma) * decay,
        phi=log_J + (y.phi - log_J) * decay,
    )


def step(acceleration, memory_target, t, y, params, dt):
    r"""One step of the splitting above.

    ``acceleration(t, x, v, theta, phi, params) -> (N, 2)`` (constrained, with
    friction); ``memory_target(x, params) -> (Gamma (E, 3, 3), log J (E,))``.
    """
    half = 0.5 * dt
    y = relax_memory(y, memory_target, params, half)
    v = y.v + half * acceleration(t, y.x, y.v, y.theta, y.phi, params)
    x = y.x + dt * v
    v = v + half * acceleration(t + dt, x, v, y.theta, y.phi, params)
    y = dataclasses.replace(y, x=x, v=v)
    return relax_memory(y, memory_target, params, half)
