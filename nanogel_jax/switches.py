"""The table of the static switches: for every choice of the sample builder
(:func:`~nanogel_jax.lattice.build_topology`) and of the :class:`~nanogel_jax.model.Model`
its default, its allowed values and the help line of its command-line option.

The builder and ``Model`` take their defaults from here, ``kinetics`` and ``chemistry``
their named choices, and the command line builds its sample and model options from it
(``cli_core.add_model_options``) without loading JAX. The traced numbers have their own
table, ``parameters.py``.
"""

from __future__ import annotations

import dataclasses
from typing import Any


@dataclasses.dataclass(frozen=True)
class Switch:
    """One static choice.

    Attributes:
        default: its value unless given.
        help: the help line of its option.
        choices: the allowed values of a named choice (``None``: a number or a switch).
        flag: the option where it is not ``--<name with dashes>``; a ``True`` default's
            flag turns it off (``--no-reform``), a ``False`` default's turns it on.
        preset: the integrator preset sets it unless given (``nanogel_jax/presets.py``;
            ``default`` is then the default preset's value).
    """

    default: Any
    help: str
    choices: tuple[str, ...] | None = None
    flag: str | None = None
    preset: bool = False

    def option(self, name: str) -> str:
        return self.flag or "--" + name.replace("_", "-")


# The sample (lattice.build_topology); rows and cols are the command line's default sample.
SAMPLE: dict[str, Switch] = {
    "rows": Switch(12, "rows of gel units"),
    "cols": Switch(15, "units per row"),
    "row_gap": Switch(1.3, "gap between facing rows (Delta)"),
    "valence": Switch(5, "interactions per node"),
    "intra_counts": Switch(False, "count the 3 intra springs of a perimeter node in the "
                           "valence (leaves 2 inter-unit bonds per node instead of 5)",
                           flag="--valence-counts-intra"),
    "pick_order": Switch("shortest", "order of initial bonds when the valence cap binds",
                         choices=("shortest", "random")),
}

# The model (model.Model); the loading is the scene's, not an option.
MODEL: dict[str, Switch] = {
    "integrator": Switch("rk4", "integrator of the motion (nanogel_jax/integrators)",
                         choices=("rk4", "heun", "euler")),
    "scheme": Switch("exact", "per-step kinetics update", choices=("exact", "published")),
    "reform_law": Switch("published", "reform rate law (nanogel_jax/kinetics.py)",
                         choices=("published", "consistent")),
    "excluded_volume": Switch(False, "never-bonded pairs closer than r_c repel"),
    "chemistry": Switch("pair", "which pairs may form bonds: pair = chemistry drawn per "
                        "node pair (stable with probability P; only labile pairs form), "
                        "any = every pair may form a labile bond whatever P",
                        choices=("pair", "any")),
    "reform": Switch(True, "broken bonds never reform", flag="--no-reform"),
    "refresh_every": Switch(1, "steps between checks of the candidate refresh trigger "
                            "(a node moved > skin/2)"),
    "skin": Switch(0.2, "candidate skin beyond r_c (Delta)"),
    "draw_substeps": Switch(1, "kinetic draws of k steps of dt/k combined into each step, "
                            "so a run at dt = k dt' shares its random numbers with a run "
                            "at dt' of the same seed", preset=True),
}

SAMPLE_DEFAULTS = {name: s.default for name, s in SAMPLE.items()}


def option_field(default: Any, help: str) -> Any:
    """A field of a scene configuration (``Stretch``, ``Creep``) with the help line of
    its option as ``metadata["help"]``: the default and the help have one home."""
    return dataclasses.field(default=default, metadata={"help": help})
MODEL_DEFAULTS = {name: s.default for name, s in MODEL.items()}
