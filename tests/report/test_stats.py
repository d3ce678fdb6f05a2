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


def test_time_to_ninety_percent_of_the_final_success():
    from hybridhrl.report.efficiency import efficiency_cells, time_to_fraction

    def row(seed, steps, success, episodes, wall):
        return {"seed": str(seed), "env_steps": str(steps), "test_success": success,
                "total_episodes": str(episodes), "wall_s": str(wall), "success": "0.9"}

    rows = [row(0, 100, "0.2", 10, 1.0), row(0, 200, "0.85", 20, 2.0), row(0, 300, "0.9", 30, 3),
            row(1, 100, "0.0", 12, 1.0), row(1, 200, "", 22, 2.0), row(1, 300, "0.0", 33, 3)]
    got = time_to_fraction(rows)
    assert got[0] == {"env_steps": 200, "episodes": 20.0, "wall_s": 2.0, "final": 0.9}
    assert got[1] is None  # never learned
    cells = efficiency_cells(rows)
    assert cells["episodes"] == "20" and cells["reached"] == "1 of 2"
    no_validation = [{**r, "test_success": ""} for r in rows]
    assert efficiency_cells(no_validation)["reached"] == "no validation"
