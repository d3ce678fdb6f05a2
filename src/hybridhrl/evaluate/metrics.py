"""Metrics of a set of episodes (DESIGN.md §5), from `EpisodeRecord`s.

Stable keys (read by later tools and users' scripts): `success`, `collision`, `off_road`,
`timeout` (fractions of episodes; they sum to 1), `behavior_reward`, `throttle_reward`,
`steering_reward`, `return`, `steps` (means over episodes). Beyond the paper: `min_ttc`
(mean over episodes of each episode's smallest TTC [s], capped at the TTC horizon),
`mean_jerk` (mean over all steps of |(jerk_long, jerk_lat)| [m/s^3]), `time_to_cross` (mean
episode duration of the successful episodes [s], None when none succeeded),
`proactive_fraction` (share of steps with option 1), and the safety metrics of planner
benchmarks: `forced_brake` (fraction of episodes in which a car reacting to the ego braked
harder than `EnvParams.hard_brake`), `safe_success` (fraction of episodes that succeeded with
no forced brake on the way) and `max_induced_decel` (mean over episodes of the hardest
braking the ego caused [m/s^2]).

Comfort (nuPlan's `ego_is_comfortable`, `evaluate.comfort`: six Savitzky-Golay-filtered
signals of the ego's trajectory against nuPlan's bounds): `comfortable` (fraction of episodes
with every signal inside its bound at every step); per signal the fraction of episodes inside
that bound, `comfortable_lon_accel`, `comfortable_lat_accel`, `comfortable_yaw_rate`,
`comfortable_yaw_accel`, `comfortable_lon_jerk`, `comfortable_jerk`; and the means over
episodes of each episode's extreme: `min_lon_accel` and `max_lon_accel` [m/s^2, signed],
`max_abs_lat_accel` [m/s^2], `max_abs_yaw_rate` [rad/s], `max_abs_yaw_accel` [rad/s^2],
`max_abs_lon_jerk` and `max_abs_jerk` [m/s^3].
"""

from __future__ import annotations

import math

import numpy as np

from hybridhrl.env.rewards import OUTCOMES
from hybridhrl.evaluate.comfort import EXTREMES, SIGNALS, comfortable, within_bounds

METRIC_KEYS = ("success", "collision", "off_road", "timeout", "behavior_reward",
               "throttle_reward", "steering_reward", "return", "steps", "min_ttc", "mean_jerk",
               "time_to_cross", "proactive_fraction", "forced_brake", "safe_success",
               "max_induced_decel", "comfortable",
               *(f"comfortable_{s}" for s in SIGNALS), *EXTREMES)


def _np(x):
    return np.asarray(x)


def summarize(rec, dt: float = 0.1) -> dict:
    """Metrics dict (plain Python floats) of a batch of episode records.

    Args:
      rec: an `EpisodeRecord` (or anything with its fields) of shape (E,), E >= 1.
      dt: step length [s], for `time_to_cross`.
    """
    outcome = _np(rec.outcome).astype(int)
    n = outcome.shape[0]
    if n < 1:
        raise ValueError("summarize needs at least one episode")
    steps = _np(rec.steps).astype(float)
    out = {name: float(np.mean(outcome == i)) for i, name in enumerate(OUTCOMES)}
    out["behavior_reward"] = float(np.mean(_np(rec.behavior_reward)))
    out["throttle_reward"] = float(np.mean(_np(rec.throttle_reward)))
    out["steering_reward"] = float(np.mean(_np(rec.steering_reward)))
    out["return"] = float(np.mean(_np(rec.ret)))
    out["steps"] = float(np.mean(steps))
    out["min_ttc"] = float(np.mean(_np(rec.min_ttc)))
    total = float(np.sum(steps))
    out["mean_jerk"] = float(np.sum(_np(rec.jerk_sum)) / total) if total > 0 else 0.0
    ok = outcome == OUTCOMES.index("success")
    out["time_to_cross"] = float(np.mean(steps[ok]) * dt) if ok.any() else None
    out["proactive_fraction"] = (float(np.sum(_np(rec.proactive_steps)) / total)
                                 if total > 0 else 0.0)
    forced = _np(rec.forced_brake).astype(bool)
    out["forced_brake"] = float(np.mean(forced))
    out["safe_success"] = float(np.mean(ok & ~forced))
    out["max_induced_decel"] = float(np.mean(_np(rec.max_induced_decel)))
    out.update(comfort_metrics(rec))
    return out


def comfort_metrics(rec) -> dict:
    """The comfort keys (module docstring) of records `rec` (E,)."""
    inside = within_bounds(rec)
    out = {"comfortable": float(np.mean(comfortable(rec)))}
    out.update({f"comfortable_{s}": float(np.mean(inside[s])) for s in SIGNALS})
    out.update({name: float(np.mean(_np(getattr(rec, name)))) for name in EXTREMES})
    return out


def outcome_interval(p: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson 95 % interval of a rate `p` measured on `n` episodes."""
    if n <= 0:
        raise ValueError(f"n = {n!r} must be >= 1")
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values, z: float = 1.96) -> tuple[float, float, float]:
    """(mean, low, high): normal-approximation 95 % interval of the mean over seeds."""
    v = np.asarray(values, float)
    m = float(np.mean(v))
    if v.size < 2:
        return m, m, m
    half = z * float(np.std(v, ddof=1)) / math.sqrt(v.size)
    return m, m - half, m + half
