"""The statistics helper against the textbook formulas."""

import math

import numpy as np

from nanogel_jax.analysis.statistics import mean_sd, mean_sem, paired


def test_mean_sem_of_the_finite_values():
    x = [0.1, 0.4, np.nan, 0.7, np.inf]
    mean, sem, n = mean_sem(x)
    assert n == 3 and mean == np.float64(1.2) / 3
    s = math.sqrt(((0.1 - 0.4) ** 2 + 0 + (0.7 - 0.4) ** 2) / 2)
    assert math.isclose(sem, s / math.sqrt(3), rel_tol=1e-12)
    assert math.isnan(mean_sem([0.3])[1]) and mean_sem([0.3])[:1] == (0.3,)
    assert all(math.isnan(v) for v in mean_sem([np.nan])[:2]) and mean_sem([])[2] == 0


def test_paired_difference():
    a, b = np.array([0.3, 0.5, 0.2, 0.6]), np.array([0.1, 0.2, 0.25, 0.1])
    out = paired(a, b)
    d = a - b
    assert out["n"] == 4 and out["positive"] == 3
    assert math.isclose(out["mean"], d.mean(), rel_tol=1e-12)
    assert math.isclose(out["sem"], d.std(ddof=1) / 2, rel_tol=1e-12)
    assert math.isclose(out["z"], out["mean"] / out["sem"], rel_tol=1e-12)
    assert math.isnan(paired([1.0, 2.0], [0.5, 1.5])["z"])  # equal differences: sem 0


def test_mean_sd_of_the_finite_values():
    mean, sd, n = mean_sd([1.0, np.nan, 3.0, np.inf, 2.0])
    assert (mean, sd, n) == (2.0, 1.0, 3)
    assert mean_sd([5.0])[0] == 5.0 and math.isnan(mean_sd([5.0])[1])
    assert math.isnan(mean_sd([np.nan])[0]) and mean_sd([np.nan])[2] == 0
