"""Viscoelastic gel particles: the gel lattice spring model (gLSM), docs/model.md section 5.

Modules, each one idea: ``params`` (traced parameters and their validation),
``geometry`` (element geometry), ``energy`` (the two energy forms and nodal
forces), ``state`` (positions, velocities, memory), ``verlet`` (the splitting
integrator for second-order dynamics with memory), ``dynamics`` (equation of
motion, constraints, the ``lax.scan`` driver and its error report),
``equilibrium`` (static limits), ``scenes`` (element and hexagon creep and
relaxation), ``plotting`` and ``cli``.
"""

from .dynamics import GelSimulationError, simulate
from .energy import DEFAULT_FORM, ENERGY_FORMS, make_forces, total_energy
from .params import GelParams, validate
from .scenes import creep, relaxation
from .state import GelState

__all__ = [
    "DEFAULT_FORM",
    "ENERGY_FORMS",
    "GelParams",
    "GelSimulationError",
    "GelState",
    "creep",
    "make_forces",
    "relaxation",
    "simulate",
    "total_energy",
    "validate",
]
