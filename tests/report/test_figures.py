"""Every figure function on a tiny synthetic run gives a non-empty PNG of the expected size."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from hybridhrl.report import figures


def _rows(seeds=2, chunks=4, validate=True):
    rows = []
    for c in range(chunks):
        for s in range(seeds):
            r = {"chunk": str(c), "seed": str(s), "env_steps": str(800 * (c + 1)),
                 "success": str(0.2 * c + 0.05 * s), "collision": "0.1", "timeout": "0.05",
                 "r_behavior": str(10.0 * c), "r_throttle": "1", "r_steering": "2"}
            for k in ("success", "collision", "timeout", "forced_brake", "behavior_reward",
                      "throttle_reward", "steering_reward"):
                r[f"test_{k}"] = str(0.1 * c + 0.02 * s) if validate and c % 2 else ""
            rows.append(r)
    return rows


def test_seed_curves_keep_the_steps_every_seed_has():
    x, v = figures.seed_curves(_rows(), "test_success")
    np.testing.assert_array_equal(x, [1600, 3200])
    assert v.shape == (2, 2) and v[1, 0] == pytest.approx(0.12)
    assert figures.seed_curves(_rows(), "no_such_column") is None


@pytest.mark.parametrize("validate", [True, False])
def test_each_figure_writes_a_png_of_the_expected_size(tmp_path, validate):
    rows = _rows(validate=validate)
    paths = [figures.rates_figure(tmp_path / "a.png", rows, "rates"),
             figures.rewards_figure(tmp_path / "b.png", rows, "rewards"),
             figures.comparison_figure(tmp_path / "c.png", {"x": rows, "y": _rows(seeds=1)},
                                       "comparison")]
    for p in paths:
        img = iio.imread(p)
        assert img.shape[:2] == (400, 640)
        assert img.std() > 0  # something drawn


def test_episode_figures_write_pngs(tmp_path):
    from hybridhrl.evaluate.rollout import Trajectory

    t = np.arange(50, dtype=np.float32)
    one = {"x": np.full(50, 1.75), "y": t - 40.0, "heading": np.full(50, 1.57),
           "speed": 0.2 * t, "option": (t > 20).astype(np.int32), "waypoint": np.zeros(50),
           "alive": t < 45}
    trace = Trajectory(**{k: np.stack([v, v]) for k, v in one.items()})
    for f in (figures.velocity_figure, figures.trajectory_figure):
        img = iio.imread(f(tmp_path / f"{f.__name__}.png", trace, "episodes"))
        assert img.shape[:2] == (400, 640) and img.std() > 0


def test_flow_figure_writes_a_png(tmp_path):
    series = {"rule": [(400.0, 0.9, 0.6), (200.0, 0.95, 0.5)], "hrl": [(300.0, 0.97, 0.1)]}
    img = iio.imread(figures.flow_figure(tmp_path / "flow.png", series, "flow"))
    assert img.shape[:2] == (400, 640) and img.std() > 0
