"""The printed tables' layout: the columns and the comfort line."""

from __future__ import annotations

from hybridhrl.evaluate.metrics import METRIC_KEYS
from hybridhrl.evaluate.tables import COLUMNS, comfort_line, format_table


def test_columns_are_metrics_and_end_with_ours():
    keys = [k for k, _, _ in COLUMNS]
    assert set(keys) <= set(METRIC_KEYS)
    assert keys[-3:] == ["forced_brake", "safe_success", "comfortable"]


def test_comfort_line_spells_out_every_bound():
    m = {"comfortable": 0.25, "comfortable_lon_accel": 0.5, "comfortable_lat_accel": 1.0,
         "comfortable_yaw_rate": 0.75, "comfortable_yaw_accel": 1.0,
         "comfortable_lon_jerk": 0.9, "comfortable_jerk": 1.0, "min_lon_accel": -3.1,
         "max_lon_accel": 2.61, "max_abs_lat_accel": 2.0, "max_abs_yaw_rate": 0.5,
         "max_abs_yaw_accel": 0.4, "max_abs_lon_jerk": 3.0, "max_abs_jerk": 2.5}
    line = comfort_line(m)
    assert line.startswith("comfortable 25.0% (nuPlan bounds")
    assert "lon accel 50.0% [-3.10, 2.61] m/s^2 | lat accel 100.0% 2.00 m/s^2" in line
    assert "yaw rate 75.0% 0.50 rad/s" in line and line.endswith("jerk 100.0% 2.50 m/s^3")
    assert comfort_line({"success": 1.0}) is None  # a result from before the metric


def test_a_result_without_comfort_shows_a_dash():
    text = format_table([("old", {"success": 0.5})])
    assert text.splitlines()[-1].replace(" ", "").endswith("|50.0%|-|-|-")
