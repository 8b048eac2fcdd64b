"""nanogel_jax: differentiable simulation of self-healing nanogel networks.

Quick start::

    import nanogel_jax as ng
    model = ng.make_model(12, 15)                  # 12 rows x 15 units, RK4, kinetics on
    params = ng.Params(P=0.8)
    state = ng.prepare(model, ng.init_state(model, seed=0), params)
    state, traj = ng.run(model, state, params, 1000, observables=("n_total",))
"""

__version__ = "0.1.0"

from . import units
from .checkpoint import load_state, save_state
from .lattice import Topology, bond_census, build_topology, initial_bonds
from .model import Model, init_state, make_model, make_step, stack_states
from .params import Params, validate
from .plotting import draw_sample
from .scenes.prepare import prepare
from .simulate import NonFiniteError, Trajectory, run
from .state import BondTable, NetworkState, bond_counts, describe_error

__all__ = [
    "BondTable",
    "Model",
    "NetworkState",
    "NonFiniteError",
    "Params",
    "Topology",
    "Trajectory",
    "bond_census",
    "bond_counts",
    "build_topology",
    "describe_error",
    "draw_sample",
    "init_state",
    "load_state",
    "initial_bonds",
    "make_model",
    "make_step",
    "prepare",
    "run",
    "save_state",
    "stack_states",
    "units",
    "validate",
]
