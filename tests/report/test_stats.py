"""Statistics over seeds: known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hybridhrl.report.stats import bootstrap_interval, interquartile_mean, probability_better


def test_bootstrap_of_a_fair_coin_matches_the_normal_interval():
    values = np.array([0.0, 1.0] * 200)  # mean 0.5, standard error 0.5 / sqrt(400) = 0.025
    mean, lo, hi = bootstrap_interval(values)
    assert mean == 0.5
    assert lo == pytest.approx(0.5 - 1.96 * 0.025, abs=0.01)
    assert hi == pytest.approx(0.5 + 1.96 * 0.025, abs=0.01)


def test_bootstrap_is_reproducible_and_degenerate_samples_give_the_point():
    assert bootstrap_interval([0.2, 0.9, 0.5]) == bootstrap_interval([0.2, 0.9, 0.5])
    assert bootstrap_interval([0.7]) == (0.7, 0.7, 0.7)
    assert bootstrap_interval([0.3, 0.3, 0.3]) == pytest.approx((0.3, 0.3, 0.3))
    with pytest.raises(ValueError, match="no values"):
        bootstrap_interval([])
    with pytest.raises(ValueError, match="finite"):
        bootstrap_interval([0.1, float("nan")])


def test_interquartile_mean_drops_the_outer_quarters():
    assert interquartile_mean([-100, 1, 2, 3, 4, 5, 6, 100]) == pytest.approx(3.5)


def test_probability_better_counts_pairs_and_half_ties():
    assert probability_better([1.0, 2.0], [2.0]) == pytest.approx(0.25)
    assert probability_better([3.0, 4.0], [1.0, 2.0]) == 1.0
    assert probability_better([1.0], [1.0]) == 0.5
    with pytest.raises(ValueError):
        probability_better([], [1.0])
