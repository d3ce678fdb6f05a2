"""Comfort (nuPlan's ego_is_comfortable): the Savitzky-Golay filter against closed forms and
scipy, the bounds, hand-made trajectories that break exactly one bound, alive masking."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.evaluate import comfort
from hybridhrl.evaluate.comfort import (
    BOUNDS,
    comfortable,
    episode_extremes,
    filtered_signals,
    savgol,
    unwrap,
    within_bounds,
)

DT = 0.1
FILTERS = [comfort.ACCEL_FILTER, comfort.YAW_RATE_FILTER, comfort.YAW_ACCEL_FILTER,
           comfort.JERK_FILTER]


def test_the_bounds_are_nuplans():
    assert BOUNDS == {"lon_accel": (-4.05, 2.40), "lat_accel": (-4.89, 4.89),
                      "yaw_rate": (-0.95, 0.95), "yaw_accel": (-1.93, 1.93),
                      "lon_jerk": (-4.13, 4.13), "jerk": (-8.37, 8.37)}
    assert (comfort.ACCEL_FILTER, comfort.YAW_RATE_FILTER, comfort.YAW_ACCEL_FILTER,
            comfort.JERK_FILTER) == ((8, 2, 0), (5, 2, 1), (5, 3, 2), (15, 2, 1))
    assert set(comfort.EXTREMES) == set(comfort.Extremes._fields)


@pytest.mark.parametrize("window,order,deriv", FILTERS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 8, 15, 16, 40])
def test_a_polynomial_of_the_filters_order_is_reproduced_exactly(window, order, deriv, n):
    """At every sample, edges and episodes shorter than the window included: the filter of
    a polynomial of degree min(order, n - 1) is its derivative (an even window's inner
    samples, as scipy's, the derivative half a sample later)."""
    degree = min(order, n - 1)
    coef = np.array([0.7, -1.3, 0.4, 0.25])[:degree + 1]  # c0 + c1 t + ... [t in s]
    t = np.arange(n) * DT
    x = np.polyval(coef[::-1], t)
    m = min(window, n)
    inner = (np.arange(n) >= m // 2) & (np.arange(n) < n - m // 2)
    at = t + np.where(inner & (m % 2 == 0), DT / 2, 0.0)
    want = np.polyval(np.polyder(coef[::-1], deriv), at) if deriv <= degree else 0 * t
    pad = np.concatenate([x, np.full(50, 1e3)])  # samples after the end must not count
    got = np.asarray(savgol(jnp.asarray(pad, jnp.float32), n, window, order, deriv, DT))[:n]
    np.testing.assert_allclose(got, want, atol=2e-3 * 10 ** deriv)


@pytest.mark.parametrize("window,order,deriv", FILTERS)
@pytest.mark.parametrize("n", [3, 6, 10, 15, 16, 41])
def test_the_filter_is_scipys_interp_mode(window, order, deriv, n):
    """scipy.signal.savgol_filter(mode="interp"), nuPlan's filter; an episode shorter than
    the window with nuPlan's window min(window, n) (and an order below it)."""
    signal = pytest.importorskip("scipy.signal")
    x = np.random.default_rng(n).normal(size=n)
    m = min(window, n)
    want = signal.savgol_filter(x, m, min(order, m - 1), deriv=deriv, delta=DT, mode="interp")
    got = np.asarray(savgol(jnp.asarray(np.pad(x, (0, 9)), jnp.float32), n, window, order,
                            deriv, DT))[:n]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * 10 ** deriv)


def test_constant_acceleration_has_no_jerk_and_a_ramp_its_slope():
    n = 60
    const = _samples(n, lon=lambda t: -2.0 + 0 * t)
    e = episode_extremes(jnp.asarray(const), jnp.ones(n, bool), DT)
    assert float(e.min_lon_accel) == pytest.approx(-2.0, abs=1e-5)
    assert float(e.max_lon_accel) == pytest.approx(-2.0, abs=1e-5)
    assert float(e.max_abs_lon_jerk) == pytest.approx(0.0, abs=1e-3)
    assert float(e.max_abs_jerk) == pytest.approx(0.0, abs=1e-3)
    ramp = _samples(n, lon=lambda t: 0.5 + 0.8 * t)  # 0.8 m/s^3
    sig = filtered_signals(jnp.asarray(ramp), n, DT)
    inner = slice(15, n - 15)  # where the jerk filter sees no edge of the smoothing
    np.testing.assert_allclose(np.asarray(sig["lon_jerk"])[inner], 0.8, atol=1e-3)
    np.testing.assert_allclose(np.asarray(sig["jerk"])[inner], 0.8, atol=1e-3)
    # Near the ends, scipy's even-window half-sample lead (nuPlan's window of 8) steps the
    # smoothed ramp by half a sample's change, which the jerk filter reads as extra jerk.
    e = episode_extremes(jnp.asarray(ramp), jnp.ones(n, bool), DT)
    assert 0.8 < float(e.max_abs_lon_jerk) < 0.95


def test_unwrap_removes_the_turns():
    h = np.array([3.0, 3.1, -3.1, -3.0, 3.1, 2.9], np.float32)
    np.testing.assert_allclose(np.diff(np.asarray(unwrap(jnp.asarray(h)))),
                               [0.1, 2 * np.pi - 6.2, 0.1, 6.1 - 2 * np.pi, -0.2], atol=1e-5)


def _samples(n, lon=None, yaw_rate=None, speed=5.0, heading0=2.0):
    """(n, 3) `comfort_sample` rows of a hand-made trajectory: longitudinal acceleration and
    yaw rate as functions of time [s], constant speed [m/s]; the heading integrates the yaw
    rate and is wrapped into [-pi, pi) as the simulator's."""
    t = np.arange(1, n + 1) * DT
    a = np.zeros(n) if lon is None else lon(t)
    w = np.zeros(n) if yaw_rate is None else yaw_rate(t)
    h = heading0 + np.cumsum(w) * DT
    return np.stack([a, speed * w, (h + np.pi) % (2 * np.pi) - np.pi], -1).astype(np.float32)


def _pulse(amplitude, length, start=2.0):
    """A smooth sin^2 pulse of `length` seconds."""
    def f(t):
        inside = (t > start) & (t < start + length)
        return amplitude * np.where(inside, np.sin(np.pi * (t - start) / length) ** 2, 0.0)
    return f


def _wave(amplitude, period):
    return lambda t: amplitude * np.sin(2 * np.pi * t / period)


ONE_BOUND = {  # trajectory breaking that bound and no other (the heading crosses +-pi)
    "lon_accel": dict(lon=_pulse(-4.5, 6.0)),  # a 4.5 m/s^2 brake, gently applied
    "lat_accel": dict(yaw_rate=_pulse(0.9, 6.0), speed=6.0),  # 5.4 m/s^2 in a long curve
    "yaw_rate": dict(yaw_rate=_pulse(1.0, 6.0), speed=2.0),  # 1 rad/s, slowly
    "yaw_accel": dict(yaw_rate=_pulse(0.8, 1.0), speed=2.0),  # a quick flick of the wheel
    "lon_jerk": dict(lon=_wave(2.0, 3.0)),  # +-2 m/s^2 every 1.5 s
    "jerk": dict(yaw_rate=_wave(0.8, 3.0), speed=5.0),  # weaving, +-4 m/s^2 sideways
}


@pytest.mark.parametrize("broken", list(ONE_BOUND))
def test_a_trajectory_that_breaks_exactly_one_bound(broken):
    n = 200
    e = episode_extremes(jnp.asarray(_samples(n, **ONE_BOUND[broken])), jnp.ones(n, bool), DT)
    inside = within_bounds(e)
    assert [s for s, ok in inside.items() if not ok] == [broken]
    assert not comfortable(e)


def test_a_gentle_trajectory_is_comfortable():
    n = 200
    s = _samples(n, lon=_pulse(1.5, 6.0), yaw_rate=_pulse(0.5, 6.0, start=10.0), speed=4.0)
    e = episode_extremes(jnp.asarray(s), jnp.ones(n, bool), DT)
    assert all(within_bounds(e).values()) and comfortable(e)
    assert float(e.max_lon_accel) == pytest.approx(1.5, abs=0.01)
    assert float(e.max_abs_yaw_rate) == pytest.approx(0.5, abs=0.01)
    assert float(e.max_abs_lat_accel) == pytest.approx(2.0, abs=0.02)


@pytest.mark.parametrize("n", [1, 5, 37, 120])
def test_only_the_alive_steps_count(n):
    """Frozen steps after the end (here: wild values) change nothing: the extremes are those
    of the first n samples alone."""
    size = 120
    clean = _samples(size, lon=_wave(2.0, 3.0), yaw_rate=_pulse(0.5, 3.0, start=0.5))
    frozen = clean.copy()
    frozen[n:] = [[-50.0, 30.0, 1.0]]
    alive = np.arange(size) < n
    got = episode_extremes(jnp.asarray(frozen), jnp.asarray(alive), DT)
    alone = episode_extremes(jnp.asarray(clean[:n]), jnp.ones(n, bool), DT)
    for name in comfort.Extremes._fields:
        assert np.isfinite(float(getattr(got, name))), name
        assert float(getattr(got, name)) == pytest.approx(float(getattr(alone, name)),
                                                          rel=1e-5, abs=1e-4), name


def nuplan_extremes(samples):
    """The extremes as nuPlan's state extractors compute them (scipy, float64): a reference
    written from nuplan/planning/metrics/utils/state_extractors.py, step by step."""
    signal = pytest.importorskip("scipy.signal")
    n = len(samples)
    lon, lat = samples[:, 0].astype(np.float64), samples[:, 1].astype(np.float64)

    def accel(a):  # extract_ego_acceleration: window 8, order 2
        return signal.savgol_filter(a, min(8, n), 2, mode="interp")

    def jerk(a):  # extract_ego_jerk: the smoothed acceleration's derivative, window 15
        return signal.savgol_filter(accel(a), min(15, n), 2, deriv=1, delta=DT)

    psi = np.unwrap(samples[:, 2].astype(np.float64))  # phase_unwrap
    # extract_ego_yaw_rate passes no window to approximate_derivatives (its default, 5);
    # the yaw acceleration metric asks for deriv_order 2, poly_order 3.
    yaw_rate = signal.savgol_filter(psi, min(5, n), 2, deriv=1, delta=DT)
    yaw_accel = signal.savgol_filter(psi, min(5, n), 3, deriv=2, delta=DT)
    return {"min_lon_accel": accel(lon).min(), "max_lon_accel": accel(lon).max(),
            "max_abs_lat_accel": np.abs(accel(lat)).max(),
            "max_abs_yaw_rate": np.abs(yaw_rate).max(),
            "max_abs_yaw_accel": np.abs(yaw_accel).max(),
            "max_abs_lon_jerk": np.abs(jerk(lon)).max(),
            "max_abs_jerk": np.abs(jerk(np.hypot(lon, lat))).max()}


@pytest.mark.parametrize("case", [*ONE_BOUND, "noisy"])
def test_the_extremes_are_nuplans_pipeline(case):
    """Every extreme as nuPlan's extractors with scipy would give it, on the hand-made
    trajectories and on a noisy one (the heading wrapping across +-pi)."""
    n = 90
    if case == "noisy":
        rng = np.random.default_rng(7)
        s = _samples(n, lon=lambda t: rng.normal(0, 1.5, t.shape),
                     yaw_rate=lambda t: 0.4 + rng.normal(0, 0.3, t.shape), heading0=3.0)
    else:
        s = _samples(n, **ONE_BOUND[case])
    got = episode_extremes(jnp.asarray(s), jnp.ones(n, bool), DT)._asdict()
    want = nuplan_extremes(s)
    for name, value in want.items():
        assert float(got[name]) == pytest.approx(value, rel=1e-4, abs=2e-4), name
