r"""Constant stress (docs/model.md s.4, scene 1): does a sample fracture within the horizon?

Model ``loading="stress"``: a total force :math:`\pm\sigma H_0` pulls each vertical edge,
shared equally by the outward-facing perimeter nodes of the edge units, so the applied
stress :math:`\sigma` (``params.stress``) is the edge force per undeformed height
:math:`H_0`, in units of :math:`\kappa`. Every ``check_every`` steps the scene asks
whether a bonded path still joins the left edge to the right edge
(:func:`nanogel_jax.analysis.fracture.fractured`); a realisation that has fractured
freezes (it costs no further work once all have) and its fracture time is the step of
that check. :func:`run_creep` holds one prepared batch; :func:`creep_sweep` holds every
realisation of a sweep (its own P and stress each) through one batch whose fractured
rows take waiting realisations (:mod:`nanogel_jax.stream`), with the same numbers.
Bell rates never vanish, so the break probability

.. math:: p_b(\sigma) = n_{broken} / n_{total}

grows with the horizon, which is therefore a parameter (the publication's fractures
happened within about :math:`10^4` steps). Each realisation has its own preparation
and notch site (its own seed).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..switches import option_field

if TYPE_CHECKING:  # the configuration is read by the command line before JAX is needed
    from ..model import Model
    from ..params import Params


@dataclasses.dataclass(frozen=True)
class Creep:
    """Static configuration of the constant-stress scene (:func:`creep_config` gives it
    for an integrator preset). Every field's ``metadata["help"]`` is the help line of
    its option (``--horizon``, ``--check-every``)."""

    horizon: int = option_field(10_000, "steps under load per realisation")
    check_every: int = option_field(
        250, "steps between fracture checks (the resolution of fracture times)")
    chunk_checks: int = option_field(8, "checks per compiled call (progress granularity)")

    def __post_init__(self):
        for name in ("horizon", "check_every", "chunk_checks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.horizon % self.check_every:
            raise ValueError(f"horizon ({self.horizon}) must be a multiple of check_every "
                             f"({self.check_every})")


# The horizon of the constant-stress commands and their most time between fracture
# checks, in tau: 1e4 steps of the default dt = 0.01 (the publication's fractures happened
# within about 1e4 steps) and a check every 250 of them.
HORIZON_TAU = 100.0
CHECK_TAU = 2.5


def creep_config(preset: str = "default", horizon: int | None = None,
                 check_every: int | None = None) -> Creep:
    """The :class:`Creep` of an integrator preset (``nanogel_jax.presets``): ``horizon``
    defaults to :data:`HORIZON_TAU` in the preset's steps, ``check_every`` to the largest
    divisor of the horizon not above :data:`CHECK_TAU` in them (the default preset:
    10000 and 250 steps of 0.01 tau; ``fast``: 5000 and 125 steps of 0.02 tau;
    ``faster``: 2500 and 50 steps of 0.04 tau)."""
    from ..presets import PRESETS

    dt = PRESETS[preset]["dt"]
    if horizon is None:
        horizon = round(HORIZON_TAU / dt)
    if check_every is None and isinstance(horizon, int) and horizon >= 1:
        most = max(1, int(CHECK_TAU / dt + 1e-9))
        check_every = max(d for d in range(1, min(most, horizon) + 1) if horizon % d == 0)
    return Creep(horizon=horizon, check_every=check_every)


def run_creep(model: Model, state, params: Params, config: Creep = Creep(),
              progress=False) -> dict[str, np.ndarray]:
    """Hold a prepared batch at ``params.stress`` for ``config.horizon`` steps.

    Returns ``{"broken": bool (B,), "fracture_time": (B,) in tau (NaN if not broken),
    "fracture_step": int (B,) (-1 if not broken)}``.
    """
    if model.loading != "stress":
        raise ValueError(f"the creep scene needs model.loading='stress', got {model.loading!r}")
    chunk = config.check_every * config.chunk_checks
    from .. import simulate

    state, _ = simulate.run(model, state, params, config.horizon,
                            record_every=config.check_every, chunk_steps=min(chunk,
                                                                             config.horizon),
                            stop="fractured", progress=progress)
    step = np.asarray(state.stop_step)
    broken = np.asarray(state.stopped)
    return {"broken": broken, "fracture_step": np.where(broken, step, -1),
            "fracture_time": np.where(broken, step * float(params.dt), np.nan)}


def creep_sweep(model: Model, params: Params, values: dict[str, np.ndarray], prepare_rows,
                digest, config: Creep = Creep(), batch_size: int = 32, out=None,
                progress=False) -> dict[str, np.ndarray]:
    """Hold every member of a sweep at its own ``stress`` (and P, ...: ``values``, one
    entry per member) for ``config.horizon`` steps, ``batch_size`` at a time through one
    batch whose finished rows take waiting members (:func:`nanogel_jax.stream.stream`;
    ``prepare_rows`` and ``digest`` as there).

    Returns, per member, what :func:`run_creep` returns for a batch, and ``"digest"``.
    """
    if model.loading != "stress":
        raise ValueError(f"the creep scene needs model.loading='stress', got {model.loading!r}")
    from ..stream import chunk_length, stream

    done = stream(model, params, values, prepare_rows, digest, n_steps=config.horizon,
                  chunk_steps=chunk_length(config.horizon, config.check_every,
                                           config.chunk_checks),
                  record_every=config.check_every, batch_size=batch_size, stop="fractured",
                  out=out, progress=progress)
    broken = done.stopped
    return {"broken": broken, "fracture_step": np.where(broken, done.stop_step, -1),
            "fracture_time": np.where(broken, done.stop_step * float(params.dt), np.nan),
            "digest": done.digest}
