r"""Rate sweep (docs/model.md s.4, scene 4): fracture strain :math:`\varepsilon_b` versus V.

Realisations are grouped by horizon: all members pulled at one speed V (every P and
seed) form one batch, because the steps to a given strain,
:math:`\varepsilon L_0 / (2 V \Delta t)`, scale as 1/V; a batch at a fast speed then never
waits on a slow one. Each batch runs the stretch scene
(:func:`nanogel_jax.scenes.stretch.run_stretch`) with ``P`` per member, and stops when
all its members have fractured.
"""

from __future__ import annotations

import numpy as np

from ..model import Model
from ..params import Params
from .stretch import Stretch, peak_before_fracture, run_stretch


def run_rate(model: Model, state, params: Params, config: Stretch = Stretch(),
             progress=False) -> dict[str, np.ndarray]:
    """One speed: ``{"fracture_strain": (B,), "peak_stress": (B,)}`` (the peak before the
    fracture, :func:`~nanogel_jax.scenes.stretch.peak_before_fracture`) of a prepared batch
    pulled at ``config.speed`` (``params.P`` may hold one value per member)."""
    _, rec, _ = run_stretch(model, state, params, config, progress=progress,
                            snapshot_member=None)
    return {"fracture_strain": rec["fracture_strain"],
            "peak_stress": peak_before_fracture(rec)[0]}

