"""The table of the traced parameters: for every field of :class:`~nanogel_jax.Params`
its default, its allowed range and the help line of its command-line option, in the
order of the fields (the defaults' provenance: the docstring of ``params.py``).

No JAX import here: the command line builds its options from this table without loading
JAX, and ``Params`` takes its defaults and ``validate`` its ranges from it.
"""

from __future__ import annotations

import math

INF = math.inf

# name: (default, (lower, upper, lower inclusive, upper inclusive), option help)
TABLE: dict[str, tuple[float, tuple[float, float, bool, bool], str]] = {
    "kappa": (1.0, (0.0, INF, False, False), "intra-unit spring stiffness (unit of stiffness)"),
    "kappa_inter": (1.0 / 6.0, (0.0, INF, False, False), "inter-unit bond stiffness"),
    "r_cut": (2.0, (1.0, INF, False, False), "cut-off r_c of the inter-unit potential (Delta)"),
    "r0": (0.2, (0.0, INF, True, False), "Bell activation length (Delta)"),
    "U0_labile": (100.0, (0.0, INF, True, False), "labile barrier (kT)"),
    "U0_stable": (140.0, (0.0, INF, True, False), "stable barrier (kT)"),
    "kT": (2.8e-4, (0.0, INF, False, False), "thermal energy (kappa Delta^2)"),
    "mass": (1.0, (0.0, INF, False, False), "node mass in nu = sqrt(kappa_inter / m)"),
    "reform_labile": (1.0, (0.0, INF, True, False), "labile reform prefactor (units of nu)"),
    "reform_stable": (0.0, (0.0, INF, True, False), "stable reform prefactor (units of nu)"),
    "mobility": (1.0, (0.0, INF, False, False), "mobility mu"),
    "dt": (0.01, (0.0, INF, False, False), "time step (tau)"),
    "P": (0.8, (0.0, 1.0, True, True), "stable fraction assigned at preparation"),
    "stress": (0.0, (0.0, INF, True, False),
               "applied tensile stress sigma/kappa_bond (sigma/kappa with --units intra)"),
    "speed": (0.0, (0.0, INF, True, False),
              "speed V of the moving clamp (d/tau, d = 2 Delta; 0: the clamps hold still)"),
}

# Fields a scene sets from its own configuration, not options of every command: the
# pulling speed is ``Stretch.speed`` (``--speed`` of ``nanogel stretch`` and
# ``rate-sweep``, in the reading of ``--units``).
SCENE_SET = frozenset({"speed"})

NAMES = tuple(TABLE)
DEFAULTS = {name: entry[0] for name, entry in TABLE.items()}
RANGES = {name: entry[1] for name, entry in TABLE.items()}
HELP = {name: entry[2] for name, entry in TABLE.items()}


def describe_range(lo: float, hi: float, lo_in: bool, hi_in: bool) -> str:
    """``[lo, hi)`` and the like, as the refusals print it."""
    left = "[" if lo_in else "("
    right = "]" if hi_in else ")"
    return f"{left}{lo:g}, {hi:g}{right}"
