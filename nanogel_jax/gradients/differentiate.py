r"""Public entry points: gradients of run observables with respect to parameters.

* :func:`value_and_grad` -- reverse mode, for a scalar ``loss(records)``: one backward
  pass for any number of parameters, memory bounded by checkpointing (``rollout``).
* :func:`jacobian` -- forward mode, ``d records / d theta`` for every record at once
  (a few parameters, many outputs; no backward pass, so memory does not grow with the
  horizon).
* :func:`ensemble_sensitivities` -- score-function estimate of
  :math:`\partial\,\mathbb E[f_k]/\partial\theta` for every record ``k`` of an
  ensemble, with standard errors.

The estimators are described in :mod:`nanogel_jax.gradients.estimators`. Every entry
point checks its input (parameter names, shapes, events) before anything compiles and
compiles once per (model, schedule, observables, parameters asked): changing parameter
values never recompiles.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np

from .. import cache, capacity, simulate
from ..driver import check_schedule
from ..model import Model
from ..params import Params, validate
from ..simulate import BATCH_AXIS
from ..state import OVERFLOW_BITS, SLOT_OVERFLOW, NetworkState
from ..step import make_step
from . import estimators
from .rollout import resolve_observables, rollout

# Growth of a forward-mode sensitivity over the run past which ``jacobian`` warns: two
# orders above every run measured (<= 8.4x without events, <= 4.2x with; docs/gradients.md).
GROWTH_WARNING = 1e3


def _step_fn(model: Model, estimator: str, wrt: tuple[str, ...], batched: bool):
    """The model's step with the kinetics strategy of ``estimator``
    (:mod:`nanogel_jax.gradients.estimators`)."""
    axis = BATCH_AXIS if batched else None  # the realisation axis of the vmaps below
    if estimator == "pathwise":
        return make_step(model, "replay" if model.kinetics else "stochastic", axis)
    if estimator == "relaxed":
        return make_step(model, "relaxed", axis)
    mechanical = any(n not in estimators.KINETIC for n in wrt)
    return make_step(model, "score", axis, positions_gradient=mechanical)


def _inputs(model, state, params, n_steps, estimator, events, record_every, checkpoint_every):
    """Validate everything on the host; returns ``(state, xs, start, batched, schedule)``."""
    if not isinstance(model, Model):
        raise TypeError(f"model must be a nanogel_jax.Model, got {type(model).__name__}")
    simulate.check_state(model, state)
    if all(jnp.ndim(x) == 0 for x in jax.tree_util.tree_leaves(params)):
        validate(params)
    else:
        raise ValueError("gradients need scalar parameters (a batch of states is allowed, "
                         "a batch of Params is not)")
    schedule = check_schedule(n_steps, record_every, checkpoint_every)
    batched = np.ndim(state.step) == 1
    xs = None
    if estimator == "pathwise" and model.kinetics:
        if events is None:
            raise ValueError(
                "pathwise gradients of a model with kinetics replay a realisation's bond "
                "events: pass events=trajectory.events from ng.run(..., record_events=True) "
                "over the same steps (or use a model with kinetics=False)")
        events = np.asarray(events)
        want = (np.shape(state.step)[0], n_steps) if batched else (n_steps,)
        if events.ndim != len(want) + 1 or events.shape[:-1] != want:
            raise ValueError(f"events must have shape {want + ('C',)} (one row of slot states "
                             f"per step), got {events.shape}")
        while events.shape[-1] > state.bonds.capacity:
            state = capacity.grow(model, state, SLOT_OVERFLOW)
        pad = state.bonds.capacity - events.shape[-1]
        events = np.pad(events, [(0, 0)] * (events.ndim - 1) + [(0, pad)])
        xs = jnp.asarray(events, state.positions.dtype)
    elif events is not None:
        raise ValueError("events are replayed only by estimator='pathwise' on a model with "
                         "kinetics; the other estimators draw or average the events")
    start = jnp.int32(int(np.max(np.asarray(state.step))))
    return state, xs, start, batched, schedule


def _theta(params: Params, wrt, dtype):
    return {n: jnp.asarray(getattr(params, n), dtype) for n in wrt}


def _grown(model, state, call, error_of, max_grow: int = 6):
    """``call(state)``, growing overflowed capacities on the host and retrying (as
    ``ng.run`` does: a replay needs the capacities its recording grew to)."""
    for _ in range(max_grow):
        out = call(state)
        codes = int(np.bitwise_or.reduce(np.asarray(error_of(out)).ravel()))
        if not codes & OVERFLOW_BITS:
            estimators.raise_on_error(codes)
            return out
        state = capacity.grow(model, state, codes & OVERFLOW_BITS)
    estimators.raise_on_error(codes)
    return out


def _realisation_fn(model, step, n_steps, schedule, obs, start_xs_batched):
    record_every, checkpoint_every = schedule
    batched, has_xs = start_xs_batched

    def realisation(theta, st, params, x, start):
        p = params.replace(**theta)
        st, recs = rollout(model, step, st, p, n_steps, record_every=record_every,
                           observables=obs, xs=x, start=start,
                           checkpoint_every=checkpoint_every)
        return recs, st.error

    if batched:
        return jax.vmap(realisation, in_axes=(None, 0, None, 0 if has_xs else None, None),
                        axis_name=BATCH_AXIS)
    return realisation


def value_and_grad(
    model: Model,
    state: NetworkState,
    params: Params,
    loss,
    *,
    wrt,
    n_steps: int,
    estimator: str = "pathwise",
    record_every: int | None = None,
    observables=("energy",),
    events=None,
    checkpoint_every: int | str | None = "auto",
):
    """Value and reverse-mode gradient of ``loss(records)`` after ``n_steps`` steps.

    Args:
        model, state, params: as for :func:`nanogel_jax.run` (``state`` may be a batch;
            then ``records`` carry a leading batch axis and ``loss`` reduces it).
        loss: ``records -> scalar``; ``records[name]`` is ``(n_records, ...)``.
        wrt: names of the Params fields to differentiate.
        estimator: ``"pathwise"`` (events replayed, or no kinetics) or ``"relaxed"``.
        events: ``trajectory.events`` of the realisation to replay (pathwise with kinetics).
        checkpoint_every: see :func:`~nanogel_jax.gradients.rollout.rollout`.

    Returns:
        ``(value, {name: gradient}, records)`` as numpy values.
    """
    if estimator == "score":
        raise ValueError("the score-function estimator estimates ensemble means: use "
                         "ensemble_sensitivities (or tune.fit_ensemble_curve)")
    wrt = estimators.check_wrt(wrt, estimator, model)
    obs = resolve_observables(observables)
    state, xs, start, batched, schedule = _inputs(model, state, params, n_steps, estimator,
                                                  events, record_every, checkpoint_every)
    key = ("value_and_grad", estimator, n_steps, schedule, tuple(obs.items()), wrt, loss,
           batched, xs is not None)

    def build():
        f = _realisation_fn(model, _step_fn(model, estimator, wrt, batched), n_steps,
                            schedule, obs, (batched, xs is not None))

        def objective(theta, st, params, x, start):
            recs, err = f(theta, st, params, x, start)
            return loss(recs), (recs, err)

        return jax.jit(jax.value_and_grad(objective, has_aux=True))

    fn = cache.cached(model, "gradients", key, build)
    theta = _theta(params, wrt, state.positions.dtype)
    (value, (recs, err)), grads = _grown(
        model, state, lambda st: fn(theta, st, params, xs, start), lambda out: out[0][1][1])
    return (np.asarray(value), {k: np.asarray(v) for k, v in grads.items()},
            {k: np.asarray(v) for k, v in recs.items()})


def jacobian(
    model: Model,
    state: NetworkState,
    params: Params,
    *,
    wrt,
    n_steps: int,
    estimator: str = "pathwise",
    record_every: int | None = None,
    observables=("stress",),
    events=None,
):
    """Records and their forward-mode derivatives ``d records[name] / d theta``.

    Returns ``(records, jac)`` with ``jac[name][param]`` shaped like ``records[name]``.
    For ``estimator="score"`` the derivatives are those at fixed events, and
    ``jac["log_prob"][param]`` is the score :math:`\\sum_n \\partial_\\theta \\log p(e_n)`
    accumulated up to each record (see :func:`ensemble_sensitivities`).
    """
    wrt = estimators.check_wrt(wrt, estimator, model)
    obs = resolve_observables(observables)
    state, xs, start, batched, schedule = _inputs(model, state, params, n_steps, estimator,
                                                  events, record_every, None)
    key = ("jacobian", estimator, n_steps, schedule, tuple(obs.items()), wrt, batched,
           xs is not None)

    def build():
        f = _realisation_fn(model, _step_fn(model, estimator, wrt, batched), n_steps,
                            schedule, obs, (False, xs is not None))
        def both(theta, st, params, x, start):
            # one jvp per parameter; vmap over the tangents leaves the primal unbatched
            names = list(theta)
            eye = jnp.eye(len(names), dtype=st.positions.dtype)
            tangents = {n: eye[k] for k, n in enumerate(names)}

            def push(t):
                return jax.jvp(lambda th: f(th, st, params, x, start), (theta,), (t,),
                               has_aux=True)

            recs, tang, err = jax.vmap(push)(tangents)
            recs = jax.tree_util.tree_map(lambda a: a[0], recs)
            jac = {k: {n: v[i] for i, n in enumerate(names)} for k, v in tang.items()}
            return recs, jac, err[0]

        if batched:
            both = jax.vmap(both, in_axes=(None, 0, None, 0 if xs is not None else None, None),
                            axis_name=BATCH_AXIS)
        return jax.jit(both)

    fn = cache.cached(model, "gradients", key, build)
    theta = _theta(params, wrt, state.positions.dtype)
    recs, jac, err = _grown(model, state, lambda st: fn(theta, st, params, xs, start),
                            lambda out: out[2])
    jac = {k: {p: _tangent(d) for p, d in v.items()} for k, v in jac.items()}
    _warn_on_growth(jac, batched)
    return {k: np.asarray(v) for k, v in recs.items()}, jac


def _warn_on_growth(jac, batched: bool) -> None:
    """Warn where a sensitivity grew by more than ``GROWTH_WARNING`` from the first record
    to the last: the trajectory amplifies perturbations (chaos, or forces jumping at
    r_c), and gradients over such horizons are exact for the realisation but useless
    as estimates of anything smoother."""
    for name, per_param in jac.items():
        if name == "log_prob":
            continue
        for p, d in per_param.items():
            d = d if batched else d[None]
            if d.shape[1] < 2:
                continue
            size = np.sqrt(np.sum(d.reshape(d.shape[0], d.shape[1], -1) ** 2, axis=(0, 2)))
            if size[0] > 0 and size[-1] > GROWTH_WARNING * size[0]:
                warnings.warn(f"d {name} / d {p} grew by a factor {size[-1] / size[0]:.3g} "
                              f"over the run: the dynamics amplifies perturbations on this "
                              f"horizon (see docs/gradients.md, chaotic horizons)",
                              RuntimeWarning, stacklevel=3)


def _tangent(d):
    """A forward-mode derivative as numpy; integer observables (counts) have none: 0."""
    if d.dtype == jax.dtypes.float0:
        return np.zeros(d.shape)
    return np.asarray(d)


def ensemble_sensitivities(
    model: Model,
    states: NetworkState,
    params: Params,
    *,
    wrt,
    n_steps: int,
    record_every: int | None = None,
    observables=("stress",),
):
    r"""Score-function estimates of :math:`\partial\,\mathbb E[f_k]/\partial\theta`.

    ``states`` is a batch of ``B >= 2`` independent realisations (``ng.stack_states``).
    For every observable ``f`` and record ``k``, with the running score
    :math:`s_{ik}` of realisation ``i`` up to record ``k`` (later events cannot change
    earlier records) and the leave-one-out baseline :math:`b_{ik}`:

    .. math:: g_{ik} = \partial_\theta f_{ik}\big|_e + (f_{ik} - b_{ik})\, s_{ik},\qquad
              \widehat{\partial_\theta \mathbb E[f_k]} = \bar g_k \pm
              \mathrm{std}(g_k)/\sqrt B.

    Returns a dict with ``mean[name]`` ``(n_records, ...)`` (the ensemble mean),
    ``samples[name]`` ``(B, n_records, ...)``, and ``grad[name][param]``,
    ``stderr[name][param]`` (shaped like ``mean[name]``).
    """
    if np.ndim(states.step) != 1:
        raise ValueError("ensemble_sensitivities needs a batch of realisations "
                         "(ng.stack_states([...]))")
    recs, jac = jacobian(model, states, params, wrt=wrt, n_steps=n_steps, estimator="score",
                         record_every=record_every, observables=observables)
    out = {"mean": {}, "samples": {}, "grad": {}, "stderr": {}}
    for name in resolve_observables(observables):
        f = recs[name]
        out["mean"][name] = f.mean(axis=0)
        out["samples"][name] = f
        out["grad"][name], out["stderr"][name] = {}, {}
        for p in jac[name]:
            score = jac["log_prob"][p].reshape(jac["log_prob"][p].shape + (1,) * (f.ndim - 2))
            g, se, _ = estimators.score_estimate(f, jac[name][p], score)
            out["grad"][name][p], out["stderr"][name][p] = g, se
    return out
