"""nanogel_jax: differentiable simulation of self-healing nanogel networks.

Quick start::

    import nanogel_jax as ng
    model = ng.make_model(12, 15)                  # 12 rows x 15 units, RK4, kinetics on
    params = ng.Params(P=0.8)
    state = ng.prepare(model, ng.init_state(model, seed=0), params)
    state, traj = ng.run(model, state, params, 1000, observables=("n_total",))

The names below are imported on first use (PEP 562), so that ``import nanogel_jax``
and the ``nanogel`` command line start without loading JAX and jax-md until they are
needed (``nanogel --help`` answers at once; an interrupt during start-up is a clean
stop).
"""

from .lazy import attach

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "load_state": "checkpoint", "save_state": "checkpoint",
    "Topology": "lattice", "bond_census": "lattice", "build_topology": "lattice",
    "initial_bonds": "lattice",
    "Model": "model", "init_state": "model", "make_model": "model", "make_step": "step",
    "member": "state", "stack_states": "state",
    "Params": "params", "validate": "params",
    "draw_sample": "plotting",
    "prepare": "scenes.prepare",
    "CapacityError": "errors", "NonFiniteError": "errors", "NonFiniteWarning": "errors",
    "Trajectory": "simulate", "run": "simulate",
    "BondTable": "state", "NetworkState": "state", "bond_counts": "state",
    "describe_error": "state",
    "use_cpu_cores": "cores",
    "with_preset": "presets",
}

__all__ = sorted([*_EXPORTS, "units"])


__getattr__, __dir__ = attach(__name__, _EXPORTS, globals())
