r"""How one step updates the bonds: a static strategy of :func:`nanogel_jax.make_step`.

Step 2 of the step (``step.make_step``) turns the bonds at the start of the step and
the pair distances :math:`r` into the bonds the motion holds fixed. Four strategies,
chosen when the step is built (``make_step(model, bond_update=...)``), each returning the
new bonds, error bits and the log-probability of the events it drew:

* ``"stochastic"``: Bell kinetics with the realisation's counter-based draws
  :math:`u = \mathrm{uniform}(\mathrm{fold\_in}(key, n))` (``kinetics.kinetics_step``);
  what ``ng.run`` does. Log-probability 0.
* ``"replay"``: the connected weights recorded by a run (``record_events``) of this
  step, no draws. Log-probability 0.
* ``"relaxed"``: each slot's weight is the probability that it is connected,
  :func:`relaxed_weights`; no draws, no candidate refresh (never-bonded pairs do not
  form). Log-probability 0.
* ``"score"``: the draws and events of ``"stochastic"``, held fixed under
  differentiation, and their log-probability :func:`event_log_prob` (the score-function
  estimator, :mod:`nanogel_jax.gradients.estimators`).

A model with ``kinetics=False`` keeps its bonds under ``"stochastic"`` (a deterministic
dynamics).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import draws, kinetics, potentials
from .params import Params

STRATEGIES = ("stochastic", "replay", "relaxed", "score")


def refreshes(model, strategy: str = "stochastic") -> bool:
    """Whether a step of this strategy refreshes the candidate pairs (formation needs
    them; the relaxed bonds never form new pairs)."""
    if strategy == "relaxed":
        return False
    return (model.kinetics or strategy == "replay") and model.reform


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


def differentiable_distances(state, bonds):
    """The slots' pair distances computed afresh from the positions: the strategies
    that differentiate through them (relaxed weights, event log-probabilities) take
    their own, so their cotangents reach the positions apart from the forces'."""
    return potentials.slot_components(state.positions, bonds)[2]


def make_bond_update(model, strategy: str = "stochastic", batch_axis: str | None = None,
                     positions_gradient: bool = True):
    """Build ``update(state, bonds, r, params, x) -> (bonds, error_bits, log_prob)``.

    ``state`` is the realisation at the start of the step (its key and step counter
    give the draws), ``bonds`` its bonds after the candidate refresh, ``r`` their pair
    distances, ``x`` this step's recorded weights (``"replay"``; otherwise unused).
    ``batch_axis`` names the ``vmap`` axis the step runs under (the valence logic is
    then skipped for the batch as a whole). ``positions_gradient=False`` (``"score"``)
    stops gradients through the distances in the log-probability: exact, and cheaper,
    when only kinetic parameters are differentiated.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"kinetics strategy must be one of {STRATEGIES}, got {strategy!r}")
    if strategy == "score" and not model.kinetics:
        raise ValueError("the score-function estimator needs a model with kinetics=True")
    inter_valence = model.topology.inter_valence

    def none(r):  # no error bits, no drawn events
        return jnp.int32(0), jnp.zeros((), r.dtype)

    if strategy == "replay":
        def update(state, bonds, r, params, x):
            bonds = bonds.replace(weight=x.astype(bonds.weight.dtype),
                                  bonded=bonds.bonded | (x > 0.5))
            return bonds, *none(r)
    elif strategy == "relaxed":
        def update(state, bonds, r, params, x):
            r = differentiable_distances(state, bonds)
            w = relaxed_weights(bonds, r, params, model.scheme, model.reform_law,
                                model.reform and model.kinetics)
            return bonds.replace(weight=w.astype(bonds.weight.dtype),
                                 bonded=bonds.bonded | (w > 0.5)), *none(r)
    elif not model.kinetics:
        def update(state, bonds, r, params, x):
            return bonds, *none(r)
    else:
        sg = jax.lax.stop_gradient
        scored = strategy == "score"

        def update(state, bonds, r, params, x):
            k = model.draw_substeps
            u = draws.substep_uniform(state.key, state.step, r.shape[0], r.dtype, model.rng, k)
            new, err = kinetics.kinetics_step(
                bonds, sg(r), u, sg(params), inter_valence=inter_valence,
                scheme=model.scheme, reform_law=model.reform_law, reform=model.reform,
                batch_axis=batch_axis, priority=kinetics.formation_priority(
                    state.key, state.step * k if k > 1 else state.step, r.shape[0]))
            new = new.replace(weight=sg(new.weight))
            if not scored:
                return new, err, none(r)[1]
            if positions_gradient:
                r = differentiable_distances(state, bonds)
            lp = event_log_prob(bonds, r if positions_gradient else sg(r), u, params,
                                model.scheme, model.reform_law, model.reform)
            return new, err, lp.astype(r.dtype)

    return update
