r"""Gradient estimators for a dynamics with discrete bond events.

The continuous motion is smooth in the parameters, the bond events are not: a bond is
connected or not. Three estimators, each the model's own step
(:func:`nanogel_jax.make_step`) with a kinetics strategy of
:mod:`nanogel_jax.bond_updates`, scanned by :func:`~nanogel_jax.gradients.rollout.rollout`,
and what each gradient means:

**pathwise under event replay** (``bond_update="replay"``; no kinetics at all for a
model with ``kinetics=False``). The connected weights of every step are the ones a run
recorded (``ng.run(..., record_events=True)``), held fixed. The gradient is the exact
derivative of *that realisation's* continuous dynamics,
:math:`\partial f(x_N(\theta; e))/\partial\theta` at fixed events :math:`e`. It
reaches the mechanical parameters (``kappa``, ``kappa_inter``, ``mobility``, ``dt``,
``stress``, ``speed``), not the kinetic ones (``kT``, ``U0_*``, ``r0``, ``reform_*``,
``mass``): with the events fixed they do not enter at all, and asking for them raises.
It is exact only while no force-bearing pair crosses :math:`r_c` (the force jumps
there; check with the ``bonded_pair_length`` observable).

**relaxed mean-field bonds** (``bond_update="relaxed"``). Each slot carries the
probability :math:`w` that it is connected (the force code multiplies by the weight),
updated with the exact one-step law of the two-state chain at the current pair distance,

.. math:: w_{n+1} = [r_n < r_c]\,\bigl(w_n (1 - p_{break}) + (1 - w_n)\, h\, p_{form}\bigr),

:math:`h = 1` for once-bonded pairs when reformation is on (``kinetics.step_probabilities``
gives :math:`p`; ``bond_updates.relaxed_weights``). For one bond at a given distance
this is the exact survival probability, and its gradients reach every kinetic
parameter. For a network it is a mean-field approximation of the ensemble mean: forces
use the mean weights (bond states and positions are treated as uncorrelated),
never-bonded candidate pairs do not form and the valence cap is not applied. Its
gradient approximates :math:`\partial\,\mathbb E[f]/\partial\theta`; how well is
measured, not assumed (``docs/gradients.md``).

**score function with a baseline** (``bond_update="score"``,
:func:`~nanogel_jax.gradients.ensemble_sensitivities`).
The stochastic run itself (the same draws as ``ng.run``), accumulating the
log-probability of every random bond event it drew (``bond_updates.event_log_prob``: a
connected bond breaking or not with :math:`p_{break}`, a free pair within :math:`r_c`
proposing to form or not with :math:`p_{form}`; the valence cap is a deterministic
function of the proposals). With events held fixed while differentiating,

.. math:: \frac{\partial\,\mathbb E[f]}{\partial\theta}
          = \mathbb E\Bigl[\frac{\partial f}{\partial\theta}\Big|_e
            + (f - b)\sum_n \frac{\partial \log p(e_n \mid x_n, \theta)}{\partial\theta}\Bigr]

exactly, for any baseline :math:`b` independent of the realisation (leave-one-out
mean here). Unbiased for every parameter, kinetic or mechanical; noisy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model import Model
from ..params import Params
from ..state import OVERFLOW_BITS, describe_error

ESTIMATORS = ("pathwise", "relaxed", "score")
# Parameters that act only through the bond kinetics.
KINETIC = ("kT", "U0_labile", "U0_stable", "r0", "reform_labile", "reform_stable", "mass")
_NOT_DIFFERENTIABLE = {
    "P": "P acts only in preparation (ng.prepare assigns stable bonds by a draw), not in "
         "the dynamics being differentiated",
    "r_cut": "the cut-off only switches forces and bonds on and off (a jump), so its "
             "derivative is zero almost everywhere and infinite at a crossing",
}


def check_wrt(wrt, estimator: str, model: Model) -> tuple[str, ...]:
    """Validate the parameter names of a gradient request (before anything compiles).

    Raises ``ValueError`` naming a static field of the model or its topology, an
    unknown name, a parameter no estimator differentiates, or a kinetic parameter asked
    of the pathwise estimator.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    if isinstance(wrt, str):
        wrt = (wrt,)
    wrt = tuple(wrt)
    if not wrt:
        raise ValueError("wrt must name at least one Params field")
    fields = [f.name for f in dataclasses.fields(Params)]
    static = {f.name for f in dataclasses.fields(Model)} | {
        f.name for f in dataclasses.fields(type(model.topology))} | {
        "n_units", "n_steps", "record_every", "seed"}
    for name in wrt:
        if name in fields:
            pass
        elif name in static:
            raise ValueError(
                f"cannot differentiate with respect to {name!r}: it is a static field of the "
                f"model or the run (it fixes shapes or compiled code), not a traced "
                f"parameter; differentiable parameters are the Params fields {fields}")
        else:
            raise ValueError(f"unknown parameter {name!r}; Params fields are {fields}")
        if name in _NOT_DIFFERENTIABLE:
            raise ValueError(f"no gradient with respect to {name!r}: {_NOT_DIFFERENTIABLE[name]}")
        if estimator == "pathwise" and name in KINETIC:
            raise ValueError(
                f"the pathwise gradient with respect to the kinetic parameter {name!r} is not "
                f"available: under event replay the bond events are fixed, so {name!r} does not "
                f"enter the replayed dynamics at all (its derivative would be identically zero, "
                f"which is not d E[f]/d {name}); use estimator='relaxed' (mean-field bonds) or "
                f"estimator='score' (unbiased, for ensemble means)")
    if len(set(wrt)) != len(wrt):
        raise ValueError(f"wrt has repeated names: {wrt}")
    return wrt


def raise_on_error(error) -> None:
    """Turn the error bits of a rollout's final state(s) into an exception."""
    codes = int(np.bitwise_or.reduce(np.asarray(error).ravel()))
    if codes & OVERFLOW_BITS:
        raise RuntimeError(
            f"{describe_error(codes)} inside a differentiated rollout, still after growing "
            f"the capacities; build the model with a larger slot_capacity / "
            f"incident_capacity")
    if codes:
        from ..simulate import NonFiniteError

        raise NonFiniteError(f"{describe_error(codes)} inside a differentiated rollout; "
                             f"reduce dt or check the parameters")


def score_estimate(f, pathwise, score):
    r"""Per-realisation estimates :math:`g_i = \partial f_i + (f_i - b_i)\, s_i` and their
    mean and standard error (``(B, ...)`` inputs; the mean's error is
    :math:`\mathrm{std}(g)/\sqrt{B}`, the leave-one-out baselines' weak coupling of the
    :math:`g_i` neglected)."""
    f, pathwise, score = (np.asarray(a, float) for a in (f, pathwise, score))
    B = f.shape[0]
    if B < 2:
        raise ValueError(f"the score-function estimator needs at least 2 realisations, got {B}")
    base = (f.sum(axis=0, keepdims=True) - f) / (B - 1)
    g = pathwise + (f - base) * score
    return g.mean(axis=0), g.std(axis=0, ddof=1) / np.sqrt(B), g
