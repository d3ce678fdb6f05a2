"""Metrics against hand-built episode outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from hybridhrl.evaluate.metrics import (
    METRIC_KEYS,
    mean_interval,
    outcome_interval,
    summarize,
)
from hybridhrl.evaluate.rollout import COLLISION, OFF_ROAD, SUCCESS, TIMEOUT, EpisodeRecord

GENTLE = dict(min_lon_accel=-1.0, max_lon_accel=1.0, max_abs_lat_accel=1.0,
              max_abs_yaw_rate=0.1, max_abs_yaw_accel=0.1, max_abs_lon_jerk=1.0,
              max_abs_jerk=1.0)  # inside every comfort bound


def _records(outcomes, steps, rets, beh, thr, ste, ttc, jerk, pro, forced=None, decel=None,
             comfort=None):
    a = lambda v, dt=float: np.asarray(v, dt)  # noqa: E731
    n = len(outcomes)
    comfort = comfort or [{}] * n
    extremes = {k: a([{**GENTLE, **c}[k] for c in comfort]) for k in GENTLE}
    return EpisodeRecord(outcome=a(outcomes, int), steps=a(steps, int), ret=a(rets),
                         behavior_reward=a(beh), throttle_reward=a(thr), steering_reward=a(ste),
                         min_ttc=a(ttc), jerk_sum=a(jerk), proactive_steps=a(pro, int),
                         forced_brake=a(forced or [False] * n, bool),
                         max_induced_decel=a(decel or [0.0] * n),
                         start_lane=np.zeros(n, int), blocked_lane=np.zeros(n, int),
                         **extremes)


def test_hand_built_outcomes():
    rec = _records(
        outcomes=[SUCCESS, SUCCESS, COLLISION, OFF_ROAD, TIMEOUT],
        steps=[50, 70, 20, 10, 300],
        rets=[90.0, 80.0, -110.0, -105.0, -160.0],
        beh=[90.0, 86.0, -104.0, -2.0, -160.0],
        thr=[88.0, 84.0, -4.0, -2.0, -60.0],
        ste=[89.0, 85.0, -4.0, -102.0, -60.0],
        ttc=[10.0, 4.0, 0.0, 10.0, 6.0],
        jerk=[100.0, 70.0, 20.0, 0.0, 60.0],
        pro=[50, 35, 20, 0, 0],
        forced=[False, True, True, False, False],
        decel=[1.0, 6.5, 8.0, 0.0, 2.0],
    )
    m = summarize(rec, dt=0.1)
    assert m["success"] == pytest.approx(0.4)
    assert m["collision"] == pytest.approx(0.2)
    assert m["off_road"] == pytest.approx(0.2)
    assert m["timeout"] == pytest.approx(0.2)
    assert m["success"] + m["collision"] + m["off_road"] + m["timeout"] == pytest.approx(1.0)
    assert m["steps"] == pytest.approx(90.0)
    assert m["return"] == pytest.approx(-41.0)
    assert m["behavior_reward"] == pytest.approx(-18.0)
    assert m["throttle_reward"] == pytest.approx(21.2)
    assert m["steering_reward"] == pytest.approx(1.6)
    assert m["min_ttc"] == pytest.approx(6.0)
    assert m["mean_jerk"] == pytest.approx(250.0 / 450.0)
    assert m["time_to_cross"] == pytest.approx(6.0)  # (50 + 70) / 2 steps * 0.1 s
    assert m["proactive_fraction"] == pytest.approx(105.0 / 450.0)
    assert m["forced_brake"] == pytest.approx(0.4)
    assert m["safe_success"] == pytest.approx(0.2)  # the second success forced a brake
    assert m["max_induced_decel"] == pytest.approx(17.5 / 5)


def test_metric_keys_are_the_summary():
    rec = _records([SUCCESS], [10], [0], [0], [0], [0], [10], [0], [0])
    assert tuple(summarize(rec)) == METRIC_KEYS
    assert METRIC_KEYS[-14:] == (
        "comfortable", "comfortable_lon_accel", "comfortable_lat_accel",
        "comfortable_yaw_rate", "comfortable_yaw_accel", "comfortable_lon_jerk",
        "comfortable_jerk", "min_lon_accel", "max_lon_accel", "max_abs_lat_accel",
        "max_abs_yaw_rate", "max_abs_yaw_accel", "max_abs_lon_jerk", "max_abs_jerk")


def test_comfort_rates_and_mean_extremes():
    """Four episodes: gentle, a hard brake, a hard launch and a sharp turn (two bounds, yaw
    rate and lateral acceleration); a value on the bound is outside (nuPlan's strict test)."""
    comfort = [{}, {"min_lon_accel": -4.05}, {"max_lon_accel": 3.0},
               {"max_abs_yaw_rate": 1.2, "max_abs_lat_accel": 5.0}]
    rec = _records([SUCCESS] * 4, [10] * 4, [0] * 4, [0] * 4, [0] * 4, [0] * 4, [10] * 4,
                   [0] * 4, [0] * 4, comfort=comfort)
    m = summarize(rec)
    assert m["comfortable"] == pytest.approx(0.25)
    assert m["comfortable_lon_accel"] == pytest.approx(0.5)
    assert m["comfortable_lat_accel"] == pytest.approx(0.75)
    assert m["comfortable_yaw_rate"] == pytest.approx(0.75)
    assert m["comfortable_yaw_accel"] == m["comfortable_lon_jerk"] == 1.0
    assert m["comfortable_jerk"] == 1.0
    assert m["min_lon_accel"] == pytest.approx((-1.0 - 4.05 - 1.0 - 1.0) / 4)
    assert m["max_lon_accel"] == pytest.approx((1.0 + 1.0 + 3.0 + 1.0) / 4)
    assert m["max_abs_yaw_rate"] == pytest.approx((0.1 * 3 + 1.2) / 4)


def test_no_success_gives_no_time_to_cross():
    rec = _records([TIMEOUT] * 2, [300, 300], [0, 0], [0, 0], [0, 0], [0, 0], [10, 10], [0, 0],
                   [0, 0])
    m = summarize(rec)
    assert m["time_to_cross"] is None and m["timeout"] == 1.0 and m["success"] == 0.0


def test_intervals():
    lo, hi = outcome_interval(0.5, 500)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(0.087, abs=0.003)
    assert outcome_interval(0.0, 10)[0] == 0.0
    m, lo, hi = mean_interval([1.0, 2.0, 3.0])
    assert m == 2.0 and lo < 2.0 < hi
    assert mean_interval([5.0]) == (5.0, 5.0, 5.0)
