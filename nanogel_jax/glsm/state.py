"""The dynamic state of a gLSM body, a pytree of positions, velocities and memory."""

from __future__ import annotations

import dataclasses

import jax


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GelState:
    r"""What changes each step (all leaves traced).

    Attributes:
      x: node positions, ``(N, 2)``.
      v: node velocities :math:`\dot x`, ``(N, 2)``.
      theta: memory metric :math:`\theta_{nm}`, :math:`\tau_R\dot\theta = -\theta + \Gamma(x)`,
        ``(E, 3, 3)``.
      phi: memory :math:`\varphi` of :math:`\log J`, :math:`\tau_R\dot\varphi = -\varphi + \log J`,
        ``(E,)``.
    """

    x: jax.Array
    v: jax.Array
    theta: jax.Array
    phi: jax.Array
