r"""What is built once per static model, kept in one place and keyed by the model's value.

A :class:`~nanogel_jax.model.Model` is compared by identity (a frozen dataclass with
``eq=False``: its :class:`~nanogel_jax.lattice.Topology` holds numpy arrays), but what
is built from it depends only on its value: the compiled chunk functions of a run
(``"simulate.chunk"``), of the preparation's type assignment (``"prepare.finish"``) and
of the gradients (``"gradients"``), the memory estimates of an ensemble
(``"ensemble.memory"``), the host neighbour list of the undeformed sample and its
jax-md functions (``"model.neighbours0"``, ``"model.neighbor_fn"``: static data of every
state's list, so a state of one model runs the compiled programs of an equal one), and
the derived models of the equilibration (``"prepare.unloaded"``) and of a preset's
preparation (``"presets.preparation"``); and, keyed by a topology's value, the
candidate pairs of its undeformed sample that every ``init_state`` reads
(``"lattice.candidate_pairs"``).

The key of a model, :func:`model_key`, is its class and the value of every field, the
topology's included: numbers, strings and switches as they are, each array by its
dtype, shape and a digest of its bytes. What ``build_topology`` makes is a function of
its construction arguments (fields of the topology), so two models built by
``make_model`` with equal arguments, or ``model.replace(...)`` back to an equal model,
share every entry and compile once, while another switch, capacity or sample, or a
topology whose arrays were changed by hand, gets its own. Each owner names its
namespace, so owners cannot overwrite one another's entries, and nothing is written
into the model.

At most :data:`MAX_ENTRIES` entries are kept: the least recently used beyond that are
dropped (and rebuilt, i.e. recompiled, if asked for again); :func:`clear` drops all.
The bound is small on purpose: a compiled XLA CPU program holds its code in several
hundred memory mappings (about 630 for the run of a 2x3 sample, measured), and a
process may hold at most ``vm.max_map_count`` (65530 by default on Linux) before the
compiler fails, so a session that kept every program of a hundred models would crash.
A sweep uses a handful of entries; 32 keep the programs of several samples at once.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np

MAX_ENTRIES = 32

_ENTRIES: collections.OrderedDict = collections.OrderedDict()


def _value(x) -> Any:
    if isinstance(x, np.ndarray):
        return (x.dtype.str, x.shape, hashlib.blake2b(np.ascontiguousarray(x).data).digest())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return (type(x), tuple(_value(getattr(x, f.name)) for f in dataclasses.fields(x)))
    return x


def model_key(model) -> tuple:
    """The model by value: its class and every field, arrays by dtype, shape and digest."""
    return _value(model)


def cached(model, namespace: str, key, build: Callable[[], Any]):
    """``build()`` once per ``namespace``, value of ``model`` and (hashable) ``key``."""
    full = (namespace, model_key(model), key)
    if full in _ENTRIES:
        _ENTRIES.move_to_end(full)
        return _ENTRIES[full]
    value = _ENTRIES[full] = build()
    while len(_ENTRIES) > MAX_ENTRIES:
        _ENTRIES.popitem(last=False)
    return value


def clear() -> None:
    """Drop every entry (the next use rebuilds and recompiles)."""
    _ENTRIES.clear()
