r"""Weibull analysis of break probabilities :math:`p_b(\sigma)` (docs/model.md s.4, scene 2).

Model: :math:`p_b(\sigma) = 1 - \exp[-(\sigma/\sigma_b)^m]`, with characteristic strength
:math:`\sigma_b` and brittleness (Weibull modulus) :math:`m`.

* :func:`fit_least_squares` (as published): a straight line through the linearised
  points, :math:`y = \ln[-\ln(1 - p_b)] = m \ln\sigma - m \ln\sigma_b`, over the
  stresses with :math:`0 < p_b < 1` (the others have infinite y). Standard errors
  from the regression (``scipy.stats.linregress``), 95% intervals from Student's t
  (:math:`\sigma_b` by the delta method on :math:`\ln\sigma_b = -b/m`).
* :func:`fit_maximum_likelihood`: the binomial likelihood of ``n_broken`` out of ``n``
  at each stress,

  .. math:: \ell(\sigma_b, m) = \sum_i k_i \ln p_i + (n_i - k_i) \ln(1 - p_i),

  maximised over :math:`(\ln\sigma_b, \ln m)` (``scipy.optimize``), with 95% intervals
  from the profile likelihood, :math:`2[\ell_{max} - \ell_{prof}(\theta)] \le
  \chi^2_{1,0.95}` (``scipy.stats.chi2``); standard errors from the observed
  information.

When every sample broke, or none did, or the data are separated (no stress with
:math:`0 < p_b < 1` and the broken ones all above the intact ones), the parameters are
not identified: the fits return NaN with a ``note`` that says so.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, stats

_LOG_M_RANGE = (math.log(1e-2), math.log(1e3))


def weibull_cdf(sigma, sigma_b, m):
    r""":math:`p_b = 1 - \exp[-(\sigma/\sigma_b)^m]`."""
    return -np.expm1(-(np.asarray(sigma, float) / sigma_b) ** m)


def _not_identified(note: str) -> dict:
    nan = float("nan")
    return {"sigma_b": nan, "m": nan, "sigma_b_se": nan, "m_se": nan,
            "sigma_b_ci95": [nan, nan], "m_ci95": [nan, nan], "note": note}


def _degenerate(sigma, k, n) -> str | None:
    """A message if the parameters are not identified by these counts, else None."""
    if np.all(k == 0):
        return (f"no sample broke at any stress (max sigma = {sigma.max():g}): sigma_b is "
                "above the range tested; raise the stresses or the horizon")
    if np.all(k == n):
        return (f"every sample broke at every stress (min sigma = {sigma.min():g}): sigma_b "
                "is below the range tested; lower the stresses or the horizon")
    inner = (k > 0) & (k < n)
    if not inner.any() and sigma[k == n].min() > sigma[k == 0].max():
        return (f"no stress with 0 < p_b < 1: the data are a step between sigma = "
                f"{sigma[k == 0].max():g} (none broke) and {sigma[k == n].min():g} (all "
                "broke), so m is unbounded; test stresses in between")
    return None


def fit_least_squares(sigma, p_break) -> dict:
    """Published fit: linear regression of ``ln(-ln(1-p))`` on ``ln sigma`` (see module)."""
    sigma, p = np.asarray(sigma, float), np.asarray(p_break, float)
    n_like = np.ones_like(p)
    note = _degenerate(sigma, p, n_like)
    if note:
        return _not_identified(note)
    inner = (p > 0) & (p < 1)
    if inner.sum() < 2:
        return _not_identified(f"least squares needs >= 2 stresses with 0 < p_b < 1, got "
                               f"{int(inner.sum())}")
    x, y = np.log(sigma[inner]), np.log(-np.log1p(-p[inner]))
    if inner.sum() == 2:
        m = (y[1] - y[0]) / (x[1] - x[0])
        if not m > 0:
            return _not_identified(f"the 2 usable points give slope m = {m:.3g}, not "
                                   "positive")
        out = _not_identified("exactly 2 usable points: no uncertainty")
        out.update(sigma_b=float(math.exp(x[0] - y[0] / m)), m=float(m))
        return out
    reg = stats.linregress(x, y)
    m, b = reg.slope, reg.intercept
    if not m > 0:
        return _not_identified(f"least-squares slope m = {m:.3g} is not positive")
    log_sb = -b / m
    # delta method: d(log sb)/d(b) = -1/m, d/d(m) = b/m^2; cov(b, m) = -mean(x) var(m)
    var_m, var_b = reg.stderr ** 2, reg.intercept_stderr ** 2
    cov_bm = -np.mean(x) * var_m
    var_log_sb = var_b / m**2 + (b / m**2) ** 2 * var_m - 2 * (1 / m) * (b / m**2) * cov_bm
    t = stats.t.ppf(0.975, len(x) - 2)
    se_log_sb = math.sqrt(max(var_log_sb, 0.0))
    sb = math.exp(log_sb)
    return {"sigma_b": sb, "m": float(m), "sigma_b_se": sb * se_log_sb,
            "m_se": float(reg.stderr),
            "sigma_b_ci95": [math.exp(log_sb - t * se_log_sb), math.exp(log_sb + t * se_log_sb)],
            "m_ci95": [float(m - t * reg.stderr), float(m + t * reg.stderr)], "note": None,
            "n_points": int(len(x))}


def log_likelihood(theta, sigma, k, n):
    r"""Binomial :math:`\ell` at ``theta = (ln sigma_b, ln m)`` (broadcasts over leading axes)."""
    theta = np.asarray(theta, float)
    log_sb, log_m = theta[..., 0:1], theta[..., 1:2]
    z = np.exp(log_m) * (np.log(sigma) - log_sb)  # ln (sigma/sigma_b)^m
    h = np.exp(np.clip(z, -700, 700))  # cumulative hazard
    log_p = np.log(-np.expm1(-np.maximum(h, 1e-300)))
    log_q = -h
    return np.sum(k * log_p + (n - k) * log_q, axis=-1)


def fit_maximum_likelihood(sigma, n_broken, n) -> dict:
    """Binomial maximum likelihood with profile-likelihood 95% intervals (see module)."""
    sigma = np.asarray(sigma, float)
    k = np.asarray(n_broken, float)
    n = np.broadcast_to(np.asarray(n, float), k.shape)
    if np.any(sigma <= 0) or np.any(k < 0) or np.any(k > n):
        raise ValueError("need sigma > 0 and 0 <= n_broken <= n at every stress")
    note = _degenerate(sigma, k, n)
    if note:
        return _not_identified(note)

    def nll(th):
        return -log_likelihood(th, sigma, k, n)

    p = np.clip(k / n, 0.5 / n, 1 - 0.5 / n)
    ls = stats.linregress(np.log(sigma), np.log(-np.log1p(-p)))
    m0 = ls.slope if ls.slope > 0 else 1.0
    starts = [(math.log(np.median(sigma)), math.log(m0)), (-ls.intercept / m0, math.log(m0))]
    best = min((optimize.minimize(nll, s, method="Nelder-Mead",
                                  options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 4000})
                for s in starts), key=lambda r: r.fun)
    theta = best.x
    l_max = -best.fun
    crit = stats.chi2.ppf(0.95, 1) / 2

    def profile(index, value):
        """max over the other parameter with parameter ``index`` held at ``value``."""
        other = 1 - index
        bounds = (theta[other] - 8, theta[other] + 8) if other == 0 else _LOG_M_RANGE

        def f(u):
            th = np.empty(2)
            th[index], th[other] = value, u
            return nll(th)

        r = optimize.minimize_scalar(f, bounds=bounds, method="bounded",
                                     options={"xatol": 1e-7})
        return -r.fun

    def limit(index, direction):
        def g(v):
            return l_max - profile(index, v) - crit

        step, v = 0.05, theta[index]
        for _ in range(80):
            w = v + direction * step
            if index == 1 and not (_LOG_M_RANGE[0] < w < _LOG_M_RANGE[1]):
                return direction * math.inf
            if g(w) > 0:
                return optimize.brentq(g, v, w, xtol=1e-7) if direction > 0 else \
                    optimize.brentq(g, w, v, xtol=1e-7)
            v, step = w, step * 1.5
        return direction * math.inf

    ci = [[limit(i, -1), limit(i, +1)] for i in range(2)]
    # standard errors from the observed information (finite-difference Hessian)
    h = 1e-4
    H = np.empty((2, 2))
    for a in range(2):
        for b in range(2):
            ea, eb = np.eye(2)[a] * h, np.eye(2)[b] * h
            H[a, b] = (nll(theta + ea + eb) - nll(theta + ea - eb) - nll(theta - ea + eb)
                       + nll(theta - ea - eb)) / (4 * h * h)
    try:
        cov = np.linalg.inv(H)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(2, np.nan)
    sb, m = math.exp(theta[0]), math.exp(theta[1])
    return {"sigma_b": sb, "m": m, "sigma_b_se": float(sb * se[0]), "m_se": float(m * se[1]),
            "sigma_b_ci95": [math.exp(ci[0][0]), math.exp(ci[0][1])],
            "m_ci95": [math.exp(ci[1][0]), math.exp(ci[1][1])],
            "log_likelihood": float(l_max), "note": None}
