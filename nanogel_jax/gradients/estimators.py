r"""Gradient estimators for a dynamics with discrete bond events.

The continuous motion is smooth in the parameters, the bond events are not: a bond is
connected or not. Three estimators, each a one-step function for
:func:`~nanogel_jax.gradients.rollout.rollout`, and what each gradient means:

**pathwise under event replay** (:func:`replay_step`; no kinetics at all for a model
with ``kinetics=False``). The connected weights of every step are the ones a run
recorded (``ng.run(..., record_events=True)``), held fixed. The gradient is the exact
derivative of *that realisation's* continuous dynamics,
:math:`\partial f(x_N(\theta; e))/\partial\theta` at fixed events :math:`e`. It
reaches the mechanical parameters (``kappa``, ``kappa_inter``, ``mobility``, ``dt``,
``stress``, ``speed``), not the kinetic ones (``kT``, ``U0_*``, ``r0``, ``reform_*``,
``mass``): with the events fixed they do not enter at all, and asking for them raises.
It is exact only while no force-bearing pair crosses :math:`r_c` (the force jumps
there; check with the ``bonded_pair_length`` observable).

**relaxed mean-field bonds** (:func:`relaxed_step`). Each slot carries the probability
:math:`w` that it is connected (the force code multiplies by the weight), updated with
the exact one-step law of the two-state chain at the current pair distance,

.. math:: w_{n+1} = [r_n < r_c]\,\bigl(w_n (1 - p_{break}) + (1 - w_n)\, h\, p_{form}\bigr),

:math:`h = 1` for once-bonded pairs when reformation is on (``kinetics.step_probabilities``
gives :math:`p`). For one bond at a given distance this is the exact survival
probability, and its gradients reach every kinetic parameter. For a network it is a
mean-field approximation of the ensemble mean: forces use the mean weights (bond
states and positions are treated as uncorrelated), never-bonded candidate pairs do not
form and the valence cap is not applied. Its gradient approximates
:math:`\partial\,\mathbb E[f]/\partial\theta`; how well is measured, not assumed
(``docs/gradients.md``).

**score function with a baseline** (:func:`score_step`, :func:`ensemble_sensitivities`).
The stochastic run itself (the same draws as ``ng.run``), accumulating the
log-probability of every random bond event it drew (a connected bond breaking or not
with :math:`p_{break}`, a free pair within :math:`r_c` proposing to form or not with
:math:`p_{form}`; the valence cap is a deterministic function of the proposals). With
events held fixed while differentiating,

.. math:: \frac{\partial\,\mathbb E[f]}{\partial\theta}
          = \mathbb E\Bigl[\frac{\partial f}{\partial\theta}\Big|_e
            + (f - b)\sum_n \frac{\partial \log p(e_n \mid x_n, \theta)}{\partial\theta}\Bigr]

exactly, for any baseline :math:`b` independent of the realisation (leave-one-out
mean here). Unbiased for every parameter, kinetic or mechanical; noisy.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .. import candidates, draws, kinetics, potentials
from ..model import Model, make_step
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


def _zero(state):
    return jnp.zeros((), state.positions.dtype)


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


def deterministic_step(model: Model, batch_axis: str | None = None):
    """The model's own step (kinetics off: bonds frozen), in the rollout protocol.

    ``batch_axis``: the name of the ``vmap`` axis the step runs under, if any (as in
    :func:`nanogel_jax.make_step`; so do the other step builders here).
    """
    if model.kinetics:
        raise ValueError("deterministic_step needs a model with kinetics=False")
    step = make_step(model, batch_axis=batch_axis)

    def one(state, params, refresh_now, x):
        return step(state, params, refresh_now), _zero(state)

    return one


def replay_step(model: Model, batch_axis: str | None = None):
    """Replay the recorded connected weights ``x`` (``(C,)`` per step); no draws."""
    step = make_step(model, replay=True, batch_axis=batch_axis)

    def one(state, params, refresh_now, weight):
        return step(state, params, refresh_now, weight), _zero(state)

    return one


def relaxed_weights(bonds, r, params: Params, scheme: str, reform_law: str, reform: bool):
    r"""Mean-field update of the connected probabilities ``bonds.weight`` ``(C,)``.

    .. math:: w' = [r < r_c]\,\bigl(w (1 - p_{break}) + (1 - w)\, h\, p_{form}\bigr)

    with :math:`h` = once bonded (and ``reform``). For the exact scheme this is
    :math:`\pi + (w - \pi)e^{-(K_r + K_f)\Delta t}`, the two-state chain's law.
    """
    live = bonds.occupied & (r < params.r_cut)
    # rates only at live slots' distances: an empty slot (r = 0) would give an infinite
    # rate whose derivative is NaN even where the result is not selected
    r = jnp.where(live, r, 1.0)
    log_kr = kinetics.log_rupture_rate(r, bonds.labile, params)
    if reform:
        log_kf = kinetics.log_reform_rate(r, bonds.labile, params, reform_law)
    else:
        log_kf = jnp.full_like(log_kr, -jnp.inf)
    p_break, p_form = kinetics.step_probabilities(log_kr, log_kf, params.dt, scheme)
    w = bonds.weight
    h = bonds.bonded if reform else jnp.zeros_like(bonds.bonded)
    new = w * (1.0 - p_break) + (1.0 - w) * jnp.where(h, p_form, 0.0)
    return jnp.where(live, new, 0.0)


def relaxed_step(model: Model, batch_axis: str | None = None):
    """Mean-field bonds (:func:`relaxed_weights`) then the model's motion; no draws.

    Candidates are not refreshed (never-bonded pairs do not form in this estimator).
    """
    step = make_step(model, replay=True, batch_axis=batch_axis)

    def one(state, params, refresh_now, x):
        _, r = potentials.slot_vectors(state.positions, state.bonds)
        w = relaxed_weights(state.bonds, r, params, model.scheme, model.reform_law,
                            model.reform and model.kinetics)
        return step(state, params, False, w), _zero(state)

    return one


def _log1mexp(lp):
    r""":math:`\log(1 - e^{lp})` for :math:`lp < 0`, accurate at both ends."""
    return jnp.where(lp > -0.6931471805599453, jnp.log(-jnp.expm1(lp)),
                     jnp.log1p(-jnp.exp(lp)))


def event_log_prob(bonds, r, u, params: Params, scheme: str, reform_law: str, reform: bool):
    r"""Log-probability of this step's random bond events, summed over slots.

    .. math:: \log p(e) = \sum_s m_s\,[e_s \log p_s + (1 - e_s)\log(1 - p_s)],
              \quad e_s = [u_s < p_s]

    over the slots whose draw matters, :math:`m_s`: connected within :math:`r_c` (break
    with :math:`p_{break}`) and, with ``reform``, free occupied pairs within
    :math:`r_c` (propose to form with :math:`p_{form}`). The outcomes :math:`e_s` are
    those of ``kinetics.kinetics_step`` (no gradient); :math:`p_s` is differentiable.
    """
    connected = bonds.connected()
    sg = jax.lax.stop_gradient
    e = u < kinetics.event_probability(sg(r), connected, bonds, sg(params), scheme, reform_law,
                                       reform)
    log_kr = kinetics.log_rupture_rate(r, bonds.labile, params)
    if reform:
        log_kf = kinetics.log_reform_rate(r, bonds.labile, params, reform_law)
        lb, lf = kinetics.log_step_probabilities(log_kr, log_kf, params.dt, scheme)
    else:  # a plain Poisson clock: log(1 - exp(-K_r dt))
        lb, _ = kinetics.log_step_probabilities(log_kr, jnp.full_like(log_kr, -jnp.inf),
                                                params.dt, "published")
        lf = jnp.zeros_like(lb)
    lp = jnp.where(connected, lb, lf)
    lp = jnp.minimum(lp, -1e-30)  # p = 1 exactly: the outcome is certain
    inside = r < params.r_cut
    matters = connected & inside
    if reform:
        matters = matters | (bonds.occupied & ~connected & inside)
    term = jnp.where(e, lp, _log1mexp(jnp.where(e, -1.0, lp)))
    return jnp.sum(jnp.where(matters, term, 0.0))


def score_step(model: Model, positions_gradient: bool = True,
               batch_axis: str | None = None):
    """The stochastic step (same draws and events as ``ng.run``) that also returns the
    log-probability of its events (:func:`event_log_prob`).

    ``positions_gradient=False`` stops gradients through the pair distances in the
    log-probability: exact (and cheaper) when only kinetic parameters are
    differentiated, since at fixed events they do not move any node.
    """
    if not model.kinetics:
        raise ValueError("the score-function estimator needs a model with kinetics=True")
    step = make_step(model, replay=True, batch_axis=batch_axis)
    refreshing = model.reform
    valence = model.topology.inter_valence

    def one(state, params, refresh_now, x):
        bonds, neighbours, refreshed_at = state.bonds, state.neighbours, state.refreshed_at
        err = jnp.int32(0)
        if refreshing:  # as in model.make_step: refresh, then the kinetics
            bonds, neighbours, refreshed_at, err = candidates.refresh_if_moved(
                bonds, neighbours, refreshed_at, state.positions, state.notch,
                params.r_cut + model.skin, model.skin, refresh_now, batch_axis,
                labile_of=model.new_pair_labile(state.key, params, state.positions.dtype))
        _, r = potentials.slot_vectors(state.positions, bonds)
        sg = jax.lax.stop_gradient
        u = draws.uniform(state.key, state.step, r.shape[0], r.dtype, model.rng)
        drawn, kerr = kinetics.kinetics_step(bonds, sg(r), u, sg(params), inter_valence=valence,
                                             scheme=model.scheme, reform_law=model.reform_law,
                                             reform=model.reform,
                                             priority=kinetics.formation_priority(
                                                 state.key, state.step, r.shape[0]))
        lp = event_log_prob(bonds, r if positions_gradient else sg(r), u, params, model.scheme,
                            model.reform_law, model.reform)
        mid = state.replace(bonds=bonds, neighbours=neighbours, refreshed_at=refreshed_at)
        new = step(mid, params, False, sg(drawn.weight))
        bits = (err | kerr).astype(jnp.int32)
        new = new.replace(error=new.error | bits,
                          error_step=jnp.where((bits != 0) & (new.error_step < 0), state.step,
                                               new.error_step))
        frozen = (state.error != 0) | state.stopped
        new = jax.tree_util.tree_map(lambda a, b: jnp.where(frozen, a, b), state, new)
        return new, jnp.where(frozen, 0.0, lp).astype(state.positions.dtype)

    return one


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
