r"""Summary statistics over realisations, one home for the whole package.

For the finite values :math:`x_1..x_n` of a sample: the mean :math:`\bar x`, the
standard error :math:`s/\sqrt n` with the unbiased standard deviation
:math:`s^2 = \sum (x_i - \bar x)^2 / (n - 1)` (NaN below two values), and for paired
samples the same of the differences :math:`d_i = a_i - b_i`, with :math:`z = \bar d /
\mathrm{se}` and the number of positive pairs.
"""

from __future__ import annotations

import math

import numpy as np


def mean_sd(x) -> tuple[float, float, int]:
    """``(mean, standard deviation, n)`` of the finite values of ``x`` (NaN where
    undefined)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, 0
    return float(np.mean(x)), float(np.std(x, ddof=1)) if x.size > 1 else math.nan, int(x.size)


def mean_sem(x) -> tuple[float, float, int]:
    """``(mean, standard error, n)`` of the finite values of ``x`` (NaN where undefined)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, 0
    sem = float(np.std(x, ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan
    return float(np.mean(x)), sem, int(x.size)


def paired(a, b) -> dict:
    """The paired difference ``a - b`` (same seeds in the same order): ``mean``, ``sem``,
    ``z`` (NaN unless the standard error is positive), ``positive`` pairs and ``n``."""
    d = np.asarray(a, float) - np.asarray(b, float)
    mean, sem, n = mean_sem(d)
    return {"mean": mean, "sem": sem, "z": mean / sem if sem > 0 else math.nan,
            "positive": int((d > 0).sum()), "n": n}
