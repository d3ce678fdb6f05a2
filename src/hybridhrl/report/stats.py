"""Statistics over training seeds: bootstrap intervals, interquartile mean, P(A beats B).

The intervals are scipy's percentile bootstrap of the mean over seeds (each seed's shipped
policy evaluated on the same test cases); with one seed, or seeds that all agree, the interval
is the point itself.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 2000


def bootstrap_interval(values, *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                       seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean of `values` and its percentile-bootstrap interval."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("bootstrap_interval: no values")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"bootstrap_interval: values must be finite, got {x.tolist()}")
    mean = float(x.mean())
    if x.size == 1 or np.all(x == x[0]):
        return mean, mean, mean
    res = stats.bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=resamples,
                          method="percentile", rng=np.random.default_rng(seed))
    ci = res.confidence_interval
    return mean, float(ci.low), float(ci.high)


def interquartile_mean(values) -> float:
    """Mean of the middle 50 % of `values` (rliable's IQM; scipy's 25 % trimmed mean)."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("interquartile_mean: no values")
    return float(stats.trim_mean(x, 0.25))


def probability_better(a, b) -> float:
    """P(A > B) over all pairs (a_i, b_j), ties counting one half (the Mann-Whitney form)."""
    x = np.asarray(a, dtype=np.float64).ravel()[:, None]
    y = np.asarray(b, dtype=np.float64).ravel()[None, :]
    if x.size == 0 or y.size == 0:
        raise ValueError("probability_better: both samples need values")
    return float(np.mean((x > y) + 0.5 * (x == y)))
