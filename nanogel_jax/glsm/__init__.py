"""Viscoelastic gel particles: the gel lattice spring model (gLSM), docs/model.md section 5.

Modules, each one idea: ``params`` (traced parameters and their validation),
``geometry`` (element geometry), ``energy`` (the two energy forms and nodal
forces), ``state`` (positions, velocities, memory), ``verlet`` (the splitting
integrator for second-order dynamics with memory), ``dynamics`` (equation of
motion, constraints, the ``lax.scan`` driver and its error report),
``equilibrium`` (static limits), ``scenes`` (element and hexagon creep and
relaxation), ``plotting`` and ``cli``.
"""

from ..lazy import attach

# name -> module; loaded on first use (PEP 562), so the command line's glsm options are
# built without importing JAX
_EXPORTS = {
    "GelSimulationError": "dynamics", "simulate": "dynamics",
    "DEFAULT_FORM": "options", "ENERGY_FORMS": "options",
    "make_forces": "energy", "total_energy": "energy",
    "GelParams": "params", "validate": "params",
    "creep": "scenes", "relaxation": "scenes",
    "GelState": "state",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = attach(__name__, _EXPORTS, globals())
