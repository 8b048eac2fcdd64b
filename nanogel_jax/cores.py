r"""How the CPU's cores run a batch: one XLA device per core, each stepping its own members.

JAX's default CPU layout is one device whose programs split their kernels over a pool
of threads, one per core. A step of a sample of this project's size is about a hundred
small kernels (a 12x15 RK4 step: ~90 kernels of 1-4 us), too small to gain much from
being split. :func:`use_cpu_cores` lays the CPU out as one device per core instead, and
a batch is laid over the devices (``simulate.spread``, what :func:`nanogel_jax.run`
does with a batch of its own accord), each device stepping its own members as one
vmapped batch: on two cores a batch of 32 12x15 realisations runs about 1.1x faster
(``benchmarks/cpu_layout.py``) and the publication-size designs 1.2-1.7x
(``benchmarks/designs.py``; docs/performance.md "CPU layout"). One realisation runs
on one device as before, at the same speed.

Numbers do not change: the kernels are the same, and each member of a batch laid over
devices is bit for bit what it is alone (the batch votes of the step are per device,
and a vote decides only whether a branch with the same outcome runs).

The ``nanogel`` command line calls :func:`use_cpu_cores` before JAX starts; in Python
call it first (``ng.use_cpu_cores()`` right after the imports). ``NANOGEL_CPU_DEVICES``
overrides it: ``off`` keeps JAX's layout, an integer sets the number of devices. A
layout set by hand (``JAX_NUM_CPU_DEVICES``, or
``--xla_force_host_platform_device_count`` in ``XLA_FLAGS``) is left as it is.
"""

from __future__ import annotations

import os
import sys
import warnings

SWITCH = "NANOGEL_CPU_DEVICES"
_BY_HAND = ("JAX_NUM_CPU_DEVICES",)


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, so ``taskset`` and cgroup CPU
    sets count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def use_cpu_cores(cores: int | None = None, environ=os.environ) -> int | None:
    """Lay the CPU out as ``cores`` devices (default: one per available core), before
    JAX's backend starts (see the module docstring).

    Returns the number of CPU devices set, or ``None`` where the layout is left as it is:
    ``NANOGEL_CPU_DEVICES=off``, a layout set by hand, one core, or a backend already
    started (a :class:`RuntimeWarning` then says so). The settings go through
    ``environ``, so processes started from this one inherit them.
    """
    choice = environ.get(SWITCH, "").strip().lower()
    if choice in ("off", "no", "false"):
        return None
    if choice:
        try:
            cores = int(choice)
        except ValueError:
            cores = 0
        if cores < 1:
            raise ValueError(f"{SWITCH} must be 'off' or a number of devices >= 1, got "
                             f"{environ[SWITCH]!r}")
    if cores is not None and (isinstance(cores, bool) or not isinstance(cores, int)
                              or cores < 1):
        raise ValueError(f"cores must be an integer >= 1, got {cores!r}")
    if any(k in environ for k in _BY_HAND) or \
            "xla_force_host_platform_device_count" in environ.get("XLA_FLAGS", ""):
        return None
    n = available_cores() if cores is None else cores
    if n < 2 and cores is None:
        return None
    jax = sys.modules.get("jax")
    if jax is not None:  # imported already: its configuration read the environment
        try:
            jax.config.update("jax_num_cpu_devices", n)
        except RuntimeError:
            warnings.warn("use_cpu_cores: JAX's backend has started already, so the CPU "
                          "layout stays as it is; call it before the first JAX operation",
                          RuntimeWarning, stacklevel=2)
            return None
    environ["JAX_NUM_CPU_DEVICES"] = str(n)
    return n


__all__ = ["SWITCH", "available_cores", "use_cpu_cores"]
