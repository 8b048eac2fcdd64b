r"""Memory a sample or a batch will need, estimated before anything is built or compiled.

A realisation's state holds, for ``C`` bond slots, ``N_p`` perimeter nodes with ``M``
incident slots each, a force list of ``F`` entries with ``M_f`` per node, ``U`` units
with ``K`` unit neighbours each, and float size ``f``:

.. math::

   B_\text{state} = C\,(20 + f) + N_p M\,(4 + f) + 12F + N_p M_f\,(4 + f)
                    + U\,(58 f + 4 K)

(slot indices, masks, weights and ranks; incident lists and signs; the force list and
its incident lists; positions, their residual, reference and refresh positions, and the
unit neighbour list with its reference centres). A compiled run keeps about
:data:`COMPILED_PER_STATE` times that per realisation (the RK4 stages, forces per slot and
the kinetics' temporaries; measured on 4x5, 8x10 and 12x15 samples with
``ensemble.estimate_memory``: 9.9, 10.0, 10.2). Building the sample allocates the unit
neighbour list from all ``U^2`` centre distances (jax-md's dense list without a cell
list), about ``U^2 (2 f + 5)`` bytes once.

:func:`check_fits` compares an estimate with the memory the machine has available
(``MemAvailable`` of ``/proc/meminfo``, else the physical memory) and refuses, with the
size it would need, what cannot fit. :func:`batch_that_fits` sizes a batch instead: the
most realisations of :func:`run_bytes` each within a budget (by default the free memory of
the devices a batch runs on, :func:`devices_free_bytes`), so the scenes run a sweep in
smaller batches where a large one would not fit.
"""

from __future__ import annotations

import math
import os
import re

COMPILED_PER_STATE = 10.5
GIB = 2.0**30


def available_bytes() -> int | None:
    """Memory available to a new allocation on this machine (``None`` if unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def state_bytes(n_slots: int, n_perimeter: int, incident: int, n_units: int,
                unit_neighbours: int, itemsize: int = 4, force_slots: int = 0,
                force_incident: int = 0) -> int:
    """Bytes of one realisation's state (the module docstring's :math:`B_\\text{state}`)."""
    f = itemsize
    return int(n_slots * (20 + f) + n_perimeter * incident * (4 + f) + 12 * force_slots
               + n_perimeter * force_incident * (4 + f)
               + n_units * (58 * f + 4 * unit_neighbours))


def run_bytes(state: int, realisations: int = 1) -> int:
    """Bytes a compiled run of ``realisations`` states of ``state`` bytes each needs."""
    return int(COMPILED_PER_STATE * state * realisations)


def build_bytes(n_units: int, itemsize: int = 4) -> int:
    """Bytes of the all-pairs unit distances that building a sample allocates once."""
    return int(n_units**2 * (2 * itemsize + 5))


def check_fits(what: str, need: int, available: int | None = None) -> None:
    """Raise ``ValueError`` if ``need`` bytes exceed what this machine has available."""
    available = available_bytes() if available is None else available
    if available is not None and need > available:
        raise ValueError(f"{what} would need about {need / GIB:.3g} GiB of memory; this "
                         f"machine has {available / GIB:.3g} GiB available")


_UNITS = {"": 1, "b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12,
          "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


def parse_size(text: str) -> int:
    """Bytes of a size such as ``8GiB``, ``500MB``, ``2.5e9`` (``ValueError`` otherwise)."""
    match = re.fullmatch(r"\s*([0-9.]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
    unit = match and match.group(2).lower()
    if not match or unit not in _UNITS:
        raise ValueError(f"a memory size must be a number of bytes with an optional unit "
                         f"({', '.join(u for u in _UNITS if u)}; e.g. 8GiB), got {text!r}")
    size = float(match.group(1)) * _UNITS[unit]
    if not math.isfinite(size) or size < 1:
        raise ValueError(f"a memory size must be at least 1 byte, got {text!r}")
    return int(size)


def devices_free_bytes(devices) -> int | None:
    """Memory a batch laid over ``devices`` can use: the free memory of each accelerator
    (``memory_stats()``: ``bytes_limit - bytes_in_use``) summed, or, for CPU devices,
    which share the host's memory, :func:`available_bytes` (``None`` if unknown)."""
    if all(d.platform == "cpu" for d in devices):
        return available_bytes()
    free = 0
    for d in devices:
        stats = d.memory_stats() or {}
        if "bytes_limit" not in stats:
            return None
        free += int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    return free


def batch_that_fits(requested: int, per_realisation: int, budget: int | None,
                    multiple: int = 1) -> int:
    """The largest batch of at most ``requested`` realisations, a multiple of ``multiple``
    (the devices) where it is smaller, whose compiled run (``per_realisation`` bytes
    each) fits in ``budget`` bytes (``None``: no limit). Raises ``ValueError`` if not even
    one realisation fits."""
    if budget is None or requested * per_realisation <= budget:
        return requested
    n = budget // per_realisation
    if n < 1:
        raise ValueError(f"one realisation needs about {per_realisation / 2**20:.3g} MiB while "
                         f"it runs, more than the memory budget of {budget / 2**20:.3g} MiB")
    return int(n if n < multiple else n // multiple * multiple)
