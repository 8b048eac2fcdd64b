"""Weibull fits: interval coverage on synthetic experiments; clear messages when degenerate."""

import numpy as np

from nanogel_jax.analysis.weibull import fit_least_squares, fit_maximum_likelihood, weibull_cdf

SIGMA_B, M, N = 0.025, 4.0, 8
SIGMA = np.linspace(0.012, 0.04, 10)  # the realistic design: 8 realisations at 10 stresses


def test_ml_intervals_cover_truth_in_90_to_99_percent():
    rng = np.random.default_rng(2024)
    p = weibull_cdf(SIGMA, SIGMA_B, M)
    hits = np.zeros(2)
    n_exp = 400
    for _ in range(n_exp):
        fit = fit_maximum_likelihood(SIGMA, rng.binomial(N, p), N)
        assert fit["note"] is None
        lo, hi = fit["sigma_b_ci95"]
        hits[0] += lo <= SIGMA_B <= hi
        lo, hi = fit["m_ci95"]
        hits[1] += lo <= M <= hi
    coverage = hits / n_exp
    assert np.all((coverage >= 0.90) & (coverage <= 0.99)), coverage


def test_fits_recover_exact_probabilities():
    p = weibull_cdf(SIGMA, SIGMA_B, M)
    ls = fit_least_squares(SIGMA, p)
    np.testing.assert_allclose([ls["sigma_b"], ls["m"]], [SIGMA_B, M], rtol=1e-9)
    big = 10**6  # huge n: the ML estimate tends to the truth
    ml = fit_maximum_likelihood(SIGMA, np.round(p * big), big)
    np.testing.assert_allclose([ml["sigma_b"], ml["m"]], [SIGMA_B, M], rtol=2e-3)


def test_all_or_none_broke_is_said_clearly():
    for fit in (fit_maximum_likelihood(SIGMA, np.zeros(10), N),
                fit_least_squares(SIGMA, np.zeros(10))):
        assert "no sample broke" in fit["note"] and np.isnan(fit["sigma_b"])
    for fit in (fit_maximum_likelihood(SIGMA, np.full(10, N), N),
                fit_least_squares(SIGMA, np.ones(10))):
        assert "every sample broke" in fit["note"] and np.isnan(fit["m"])
    step = np.where(SIGMA > 0.025, N, 0)
    assert "unbounded" in fit_maximum_likelihood(SIGMA, step, N)["note"]


def test_the_figure_shows_the_transition_window():
    from nanogel_jax.plotting.weibull import _transition_window

    sigma = [0.05, 0.08, 0.09, 0.10, 0.12]
    lo, hi = _transition_window({0.5: {"sigma": sigma, "p_break": [0, 0, 0.5, 1, 1]},
                                 1.0: {"sigma": sigma, "p_break": [0, 0, 0, 0.25, 1]}})
    pad = 0.03 * (0.12 - 0.08)
    assert (lo, hi) == (0.08 - pad, 0.12 + pad)


def test_two_points_falling_with_stress_give_no_fit():
    """Two usable stresses whose p_b falls with sigma: no positive slope, so no Weibull
    law (a note, not sigma_b = inf)."""
    fit = fit_least_squares([0.1, 0.2, 0.3], [0.0, 0.5, 0.25])
    assert np.isnan(fit["sigma_b"]) and np.isnan(fit["m"])
    assert "not positive" in fit["note"]
