r"""Gradient-based tuning with optax: fit parameters to a target curve or to targets of
yield stress and fracture strain.

Parameters are optimised in unconstrained coordinates :math:`z`, mapped to their
allowed range by a transform (``TRANSFORMS``): ``"log"`` :math:`\theta = e^z` for
strictly positive fields, ``"softplus"`` :math:`\theta = \log(1 + e^z)` for
non-negative ones, ``"identity"`` for unbounded ones (``default_transform``). The
optimiser (default ``optax.adam`` with an exponentially decaying rate) sees
:math:`\partial L/\partial z = \partial L/\partial\theta \cdot d\theta/dz`.

* :func:`fit` -- the loop: any ``objective(params) -> (loss, {name: dL/dtheta})``.
* :func:`curve_objective` -- a deterministic (kinetics off) or replayed or relaxed
  run's recorded curve against a target, relative squared error
  :math:`L = \sum_k (f_k - y_k)^2 / \sum_k y_k^2`.
* :func:`fit_ensemble_curve` -- a stochastic target: the ensemble-mean curve of
  realisations with common random numbers, gradients by the score-function estimator,
  and the fit's own uncertainty by the delta method.
* :func:`yield_fracture_loss` -- smooth yield stress and fracture strain of a curve.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..params import RANGES, Params
from . import differentiate

TRANSFORMS = ("log", "softplus", "identity")


def default_transform(name: str) -> str:
    """``"log"`` for a field that must be > 0, ``"softplus"`` for >= 0, else identity."""
    lo, hi, lo_in, _ = RANGES[name]
    if lo == 0.0 and hi == math.inf:
        return "softplus" if lo_in else "log"
    return "identity"


def to_unconstrained(value: float, transform: str) -> float:
    if transform == "log":
        return math.log(value)
    if transform == "softplus":
        return value + math.log(-math.expm1(-value))  # log(expm1(value)), stable
    return float(value)


def from_unconstrained(z: float, transform: str) -> tuple[float, float]:
    r"""``(theta, dtheta/dz)`` for unconstrained ``z``."""
    if transform == "log":
        v = math.exp(z)
        return v, v
    if transform == "softplus":
        return float(np.logaddexp(0.0, z)), 1.0 / (1.0 + math.exp(-z))
    return float(z), 1.0


@dataclasses.dataclass
class FitResult:
    """Outcome of a fit.

    Attributes:
        params: the fitted parameters.
        history: one dict per iteration: ``iteration``, ``loss``, ``grad_norm`` (in z),
            and the value of every fitted parameter.
        converged: the gradient norm fell to ``gtol`` (or the loss to ``loss_tol``).
        stderr: per-parameter standard error of the fit where known (stochastic fits).
    """

    params: Params
    history: list[dict]
    converged: bool
    stderr: dict[str, float] | None = None


def _check_fit_inputs(params: Params, wrt, transforms):
    if isinstance(wrt, str):
        wrt = (wrt,)
    transforms = dict(transforms or {})
    for name in wrt:
        transforms.setdefault(name, default_transform(name) if name in RANGES else "identity")
    for name, t in transforms.items():
        if t not in TRANSFORMS:
            raise ValueError(f"transform of {name!r} must be one of {TRANSFORMS}, got {t!r}")
        if name not in wrt:
            raise ValueError(f"transform given for {name!r}, which is not fitted (wrt={wrt})")
        v = float(np.asarray(getattr(params, name)))
        if t == "log" and not v > 0 or t == "softplus" and not v > 0:
            raise ValueError(f"start value of {name} = {v} must be > 0 for the {t} transform")
    return tuple(wrt), transforms


def fit(
    objective: Callable,
    params: Params,
    wrt,
    *,
    transforms: dict[str, str] | None = None,
    optimizer: optax.GradientTransformation | None = None,
    n_iter: int = 100,
    gtol: float = 1e-10,
    loss_tol: float = 0.0,
    report: Callable | None = print,
) -> FitResult:
    """Minimise ``objective(params) -> (loss, {name: dL/dtheta})`` over the ``wrt`` fields.

    Default optimiser: ``optax.lbfgs(learning_rate=1.0, linesearch=None)`` (quasi-Newton
    steps in z; the objective is a host function, so optax's in-graph line search does
    not apply). Reports every iteration through ``report(line)`` (None: silent). Stops
    after ``n_iter`` iterations, or when the gradient norm in z is at most ``gtol`` or
    the loss at most ``loss_tol``; returns the best iterate.
    """
    wrt, transforms = _check_fit_inputs(params, wrt, transforms)
    if not (isinstance(n_iter, int) and n_iter >= 1):
        raise ValueError(f"n_iter must be an integer >= 1, got {n_iter!r}")
    if optimizer is None:
        optimizer = optax.lbfgs(learning_rate=1.0, linesearch=None)
    z = jnp.array([to_unconstrained(float(np.asarray(getattr(params, n))), transforms[n])
                   for n in wrt])
    opt_state = optimizer.init(z)
    history: list[dict] = []
    best = (math.inf, params)
    converged = False
    for it in range(n_iter):
        values, jac = zip(*(from_unconstrained(float(zi), transforms[n])
                            for zi, n in zip(np.asarray(z), wrt, strict=True)), strict=True)
        current = params.replace(**dict(zip(wrt, values, strict=True)))
        loss, grads = objective(current)
        loss = float(loss)
        gz = jnp.array([float(grads[n]) * j for n, j in zip(wrt, jac, strict=True)])
        row = {"iteration": it, "loss": loss, "grad_norm": float(jnp.linalg.norm(gz)),
               **dict(zip(wrt, values, strict=True))}
        history.append(row)
        if report is not None:
            report(f"iter {it:4d}  loss {loss:.6e}  |grad_z| {row['grad_norm']:.3e}  "
                   + "  ".join(f"{n} {v:.6g}" for n, v in zip(wrt, values, strict=True)))
        if not math.isfinite(loss):
            raise FloatingPointError(f"loss became {loss} at iteration {it} with "
                                     f"{dict(zip(wrt, values, strict=True))}")
        if loss < best[0]:
            best = (loss, current)
        if loss <= loss_tol or row["grad_norm"] <= gtol:
            converged = True
            break
        updates, opt_state = optimizer.update(gz, opt_state, z)
        z = optax.apply_updates(z, updates)
    return FitResult(params=best[1], history=history, converged=converged)


def relative_squared_error(curve, target):
    r""":math:`\sum_k (f_k - y_k)^2 / \sum_k y_k^2`."""
    return jnp.sum((curve - target) ** 2) / jnp.sum(target ** 2)


def curve_objective(model, state, target, *, wrt, n_steps: int,
                    record_every: int, observable: str = "stress", estimator: str = "pathwise",
                    events=None, checkpoint_every="auto"):
    """``objective(params) -> (loss, grads)`` of a recorded curve against ``target``
    ``(n_records,)`` (relative squared error; see :func:`fit`)."""
    target = np.asarray(target, float)
    if target.shape != (n_steps // record_every,):
        raise ValueError(f"target must have shape ({n_steps // record_every},) (one value per "
                         f"record), got {target.shape}")
    y = jnp.asarray(target)

    def loss(records):
        return relative_squared_error(records[observable], y.astype(records[observable].dtype))

    def objective(params):
        value, grads, _ = differentiate.value_and_grad(
            model, state, params, loss, wrt=wrt, n_steps=n_steps, estimator=estimator,
            record_every=record_every, observables=(observable,), events=events,
            checkpoint_every=checkpoint_every)
        return value, grads

    return objective


def delta_method_stderr(jac, cov):
    r"""Standard errors of a least-squares fit :math:`\hat\theta` of a curve whose residual
    has covariance ``cov`` ``(K, K)``, with sensitivities ``jac`` ``(K, P)``:

    .. math:: \mathrm{Var}\,\hat\theta = A\,\Sigma A^T,\qquad A = (J^TJ)^{-1}J^T.
    """
    jac = np.asarray(jac, float)
    a = np.linalg.solve(jac.T @ jac, jac.T)
    return np.sqrt(np.diag(a @ np.asarray(cov, float) @ a.T))


def fit_ensemble_curve(model, states, params: Params, target_samples, *, wrt, n_steps: int,
                       record_every: int, observable: str = "stress", n_iter: int = 30,
                       transforms=None, optimizer=None, average_last: int | None = None,
                       report: Callable | None = print) -> FitResult:
    r"""Fit ``wrt`` so that the ensemble-mean curve of ``states`` matches the mean of
    ``target_samples`` ``(B_t, n_records)``.

    Each iteration runs the ensemble (its draws are fixed by the states' keys, so the
    same common random numbers every iteration) and estimates
    :math:`\partial\,\mathbb E[f_k]/\partial\theta` by the score function
    (:func:`~nanogel_jax.gradients.differentiate.ensemble_sensitivities`); the loss
    gradient is :math:`2\sum_k (\bar f_k - \bar y_k)\,\partial_\theta \mathbb E[f_k] /
    \sum_k \bar y_k^2`, fed to ``optimizer`` (default Adam, rate 0.05 decaying to
    0.0025 over ``n_iter``). The result is the mean of the last ``average_last`` iterates
    (default a third), with standard errors from :func:`delta_method_stderr`, the
    residual covariance being :math:`\mathrm{cov}(f)/B + \mathrm{cov}(y)/B_t`.
    """
    y_samples = np.asarray(target_samples, float)
    K = n_steps // record_every
    if y_samples.ndim != 2 or y_samples.shape[1] != K or y_samples.shape[0] < 2:
        raise ValueError(f"target_samples must have shape (B_t >= 2, {K}), got "
                         f"{y_samples.shape}")
    y = y_samples.mean(axis=0)
    last: dict = {}

    def objective(p):
        est = differentiate.ensemble_sensitivities(
            model, states, p, wrt=wrt, n_steps=n_steps, record_every=record_every,
            observables=(observable,))
        m = est["mean"][observable]
        last.update(est=est)
        scale = np.sum(y ** 2)
        grads = {n: 2.0 * np.sum((m - y) * est["grad"][observable][n]) / scale for n in wrt}
        return np.sum((m - y) ** 2) / scale, grads

    if optimizer is None:
        optimizer = optax.adam(optax.exponential_decay(0.05, n_iter, 0.05))
    res = fit(objective, params, wrt, transforms=transforms, optimizer=optimizer, n_iter=n_iter,
              gtol=0.0, report=report)
    wrt = tuple((wrt,) if isinstance(wrt, str) else wrt)
    n_avg = average_last or max(1, len(res.history) // 3)
    tail = res.history[-n_avg:]
    fitted = params.replace(**{n: float(np.mean([h[n] for h in tail])) for n in wrt})
    est = differentiate.ensemble_sensitivities(model, states, fitted, wrt=wrt, n_steps=n_steps,
                                               record_every=record_every,
                                               observables=(observable,))
    f = est["samples"][observable]
    cov = np.cov(f, rowvar=False) / f.shape[0] + np.cov(y_samples, rowvar=False) / len(y_samples)
    jac = np.stack([est["grad"][observable][n] for n in wrt], axis=1)
    se = delta_method_stderr(jac, np.atleast_2d(cov))
    return FitResult(params=fitted, history=res.history, converged=res.converged,
                     stderr=dict(zip(wrt, map(float, se), strict=True)))


def yield_fracture_loss(curve, strain, target_yield: float, target_fracture_strain: float,
                        *, sharpness: float = 50.0, threshold: float | None = None):
    r"""Relative squared misfit of a smooth yield stress and fracture strain.

    Yield stress :math:`\sigma_y = \frac{1}{\beta}\log\sum_k e^{\beta\sigma_k}` (a soft
    maximum, :math:`\beta` = ``sharpness`` / :math:`|\sigma_y^*|`, a constant, so the
    gradient is the derivative of the loss). Fracture strain, where the stress
    drops below ``threshold`` (default 5% of :math:`\sigma_y`) for good:
    :math:`\varepsilon_b = \sum_k \Delta\varepsilon_k\,
    s\bigl(\beta(\max_{k' \ge k}\sigma_{k'} - \sigma_{thr})\bigr)` with the logistic
    :math:`s`. Returns :math:`((\sigma_y - \sigma_y^*)/\sigma_y^*)^2 +
    ((\varepsilon_b - \varepsilon_b^*)/\varepsilon_b^*)^2`.
    """
    for name, v in (("target_yield", target_yield),
                    ("target_fracture_strain", target_fracture_strain),
                    ("sharpness", sharpness)):
        if not (isinstance(v, (int, float)) and v > 0):
            raise ValueError(f"{name} must be a number > 0, got {v!r}")
    curve = jnp.asarray(curve)
    strain = jnp.asarray(strain)
    beta = sharpness / target_yield
    sigma_y = jax.scipy.special.logsumexp(beta * curve) / beta
    thr = 0.05 * sigma_y if threshold is None else threshold
    ahead = jax.lax.cummax(curve, reverse=True)
    d_eps = jnp.diff(strain, prepend=0.0)
    eps_b = jnp.sum(d_eps * jax.nn.sigmoid(beta * (ahead - thr)))
    return ((sigma_y - target_yield) / target_yield) ** 2 + (
        (eps_b - target_fracture_strain) / target_fracture_strain) ** 2
