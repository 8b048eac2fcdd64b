r"""Bond chemistry of the node pairs: which pairs may form bonds, and of which type.

Reading ``"pair"`` (default, docs/model.md "Bond chemistry"): the chemistry is a
property of the node pair. A pair is stable with probability :math:`P` and labile
otherwise,

.. math:: \text{stable}(i, j) = [\,u(k_{chem}, i, j) < P\,],

with :math:`u` a counter-based uniform of the realisation's chemistry key and the pair
(:func:`~nanogel_jax.draws.pair_uniform`). Preparation step 2 types every slot of the
table this way (connected, broken during the equilibration, never-bonded candidate),
and the candidate refresh types each pair it finds later with the same draw, so a
pair's chemistry does not depend on when (or in which run, batch, chunk or resumed
part) it entered the table. Only labile pairs form or reform (stable bonds reform with
``Params.reform_stable``, 0 by default): at :math:`P = 1` nothing ever forms.

Reading ``"any"``: every perimeter pair may form a labile bond whatever :math:`P`;
preparation step 2 makes each surviving bond stable with probability :math:`P`, and
broken bonds and candidates stay labile.

Before step 2 (the equilibration of step 1) every pair is labile in both readings.
"""

from __future__ import annotations

import jax

from . import draws
from .switches import MODEL

CHEMISTRIES = MODEL["chemistry"].choices
_CHEMISTRY_STREAM = 0xC4E3


def validate_chemistry(chemistry: str) -> str:
    if chemistry not in CHEMISTRIES:
        raise ValueError(f"chemistry must be one of {CHEMISTRIES}, got {chemistry!r}")
    return chemistry


def chemistry_key(key):
    """The key of a realisation's pair chemistry, from the key of its loading phase."""
    return jax.random.fold_in(key, _CHEMISTRY_STREAM)


def pair_stable(key, i, j, n_perimeter: int, P, dtype):
    r"""``stable(i, j)`` of the module docstring for the pairs ``(i, j)`` (``i < j``)."""
    return draws.pair_uniform(chemistry_key(key), i, j, n_perimeter, _CHEMISTRY_STREAM,
                              dtype) < P


def new_pair_labile(chemistry: str, key, P, n_perimeter: int, dtype):
    """``labile_of(i, j)`` for the pairs the candidate refresh inserts, or ``None`` when
    every new pair is labile (reading ``"any"``)."""
    if validate_chemistry(chemistry) == "any":
        return None

    def labile_of(i, j):
        return ~pair_stable(key, i, j, n_perimeter, P, dtype)

    return labile_of


def assign_types(chemistry: str, bonds, key, P, n_perimeter: int, draw):
    """Labile mask after preparation step 2.

    ``key``: the realisation's loading-phase key; ``draw``: uniforms ``(C,)`` of the
    reading ``"any"`` (a stable type for a surviving bond where ``draw < P``).
    """
    if validate_chemistry(chemistry) == "any":
        return bonds.labile & ~(bonds.connected() & (draw < P))
    stable = pair_stable(key, bonds.i, bonds.j, n_perimeter, P, bonds.weight.dtype)
    return bonds.occupied & ~stable
