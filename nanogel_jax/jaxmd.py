"""jax-md's spaces and neighbour lists (``jax_md.space``, ``jax_md.partition``), loaded
without the rest of jax-md.

``import jax_md`` runs the package's ``__init__``, which imports every module of it:
its rigid-body module builds its shape tables with eager JAX operations and its
``nn`` module the neural potentials, about 10 s of a fresh process on two cores
(``benchmarks/startup.py``, "first model"), for two modules this project uses. Here
the two modules (and what they import: ``util``, ``dataclasses``) are loaded from
jax-md's own files under a bare package entry that is removed again afterwards, so a
later ``import jax_md`` (by the user, in the same process) runs jax-md's ``__init__``
as usual and finds these same module objects. Where jax-md is already imported, its
modules are used as they are.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types


def _load(*names: str) -> tuple[types.ModuleType, ...]:
    if "jax_md" in sys.modules:  # imported whole already: nothing to skip
        return tuple(importlib.import_module(f"jax_md.{n}") for n in names)
    spec = importlib.util.find_spec("jax_md")
    if spec is None or spec.submodule_search_locations is None:
        raise ModuleNotFoundError("nanogel_jax needs jax-md (pip install jax-md)",
                                  name="jax_md")
    package = types.ModuleType("jax_md")
    package.__path__ = list(spec.submodule_search_locations)
    package.__spec__ = spec
    sys.modules["jax_md"] = package
    try:
        return tuple(importlib.import_module(f"jax_md.{n}") for n in names)
    finally:
        # the bare entry goes; the submodules stay, for jax-md's own __init__ to find
        del sys.modules["jax_md"]


space, partition = _load("space", "partition")
