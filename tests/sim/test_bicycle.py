"""Kinematic bicycle against closed-form motion: circles, straight lines, limits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.sim.bicycle import EgoParams, make_ego, slip_angle, step_bicycle, turning_radius

P = EgoParams()
DT = 0.1


def rollout(ego, throttle, steering, steps, p=P, dt=DT):
    def body(e, _):
        e = step_bicycle(e, throttle, steering, p, dt)
        return e, (e.x, e.y, e.heading, e.speed)

    _, traj = jax.lax.scan(body, ego, None, length=steps)
    return [np.asarray(t, np.float64) for t in traj]


def fit_circle(x, y):
    """Least-squares (Kasa) circle fit: centre (cx, cy) and radius."""
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x**2 + y**2
    (c0, c1, c2), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = c0 / 2, c1 / 2
    return cx, cy, np.sqrt(c2 + cx**2 + cy**2)


@pytest.mark.parametrize("steering", [0.2, 0.5, 1.0, -0.4])
@pytest.mark.parametrize("speed", [3.0, 8.0])
def test_constant_steering_drives_the_closed_form_circle(steering, speed):
    x0, y0, h0 = 1.0, -2.0, 0.3
    ego = make_ego(x0, y0, h0, speed)
    x, y, h, v = rollout(ego, 0.0, steering, 150)
    np.testing.assert_allclose(v, speed, rtol=1e-6)
    steer = steering * P.max_steer
    radius = float(turning_radius(steer, P))
    cx, cy, r_fit = fit_circle(x, y)
    np.testing.assert_allclose(r_fit, abs(radius), rtol=1e-3)
    # The centre lies at distance R to the left (right for negative steering) of the
    # reference point's velocity direction heading + beta.
    beta = float(slip_angle(steer, P))
    cx_ref = x0 - radius * np.sin(h0 + beta)
    cy_ref = y0 + radius * np.cos(h0 + beta)
    np.testing.assert_allclose([cx, cy], [cx_ref, cy_ref], atol=2e-3 * abs(radius))
    # Every point is on the circle, and the heading turns at v / R.
    np.testing.assert_allclose(np.hypot(x - cx_ref, y - cy_ref), abs(radius), rtol=1e-3)
    yaw = np.unwrap(np.concatenate([[h0], h]))
    np.testing.assert_allclose(np.diff(yaw), speed / radius * DT, rtol=1e-4)


def test_zero_steering_is_a_straight_line():
    ego = make_ego(0.0, 0.0, np.pi / 3, 5.0)
    x, y, h, v = rollout(ego, 0.0, 0.0, 50)
    t = DT * np.arange(1, 51)
    np.testing.assert_allclose(x, 5.0 * t * np.cos(np.pi / 3), atol=1e-4)
    np.testing.assert_allclose(y, 5.0 * t * np.sin(np.pi / 3), atol=1e-4)
    np.testing.assert_allclose(h, np.pi / 3, atol=1e-6)


def test_constant_throttle_is_uniform_acceleration():
    ego = make_ego(0.0, 0.0, 0.0, 0.0)
    x, _, _, v = rollout(ego, 0.5, 0.0, 20)
    a = 0.5 * P.max_accel
    t = DT * np.arange(1, 21)
    np.testing.assert_allclose(v, a * t, rtol=1e-5)
    np.testing.assert_allclose(x, 0.5 * a * t**2, rtol=1e-4)


def test_speed_never_negative_and_capped():
    ego = make_ego(0.0, 0.0, 0.0, 3.0)
    _, _, _, v = rollout(ego, -1.0, 0.3, 30)
    assert np.all(v >= 0.0) and v[-1] == 0.0
    fast = make_ego(0.0, 0.0, 0.0, P.max_speed - 0.1)
    _, _, _, v = rollout(fast, 1.0, 0.0, 10)
    assert np.all(v <= P.max_speed + 1e-6)
    stopped = step_bicycle(make_ego(0.0, 0.0, 0.0, 0.0), -1.0, 1.0, P, DT)
    assert float(stopped.speed) == 0.0 and float(stopped.x) == 0.0


def test_inputs_are_clipped():
    ego = make_ego(0.0, 0.0, 0.0, 5.0)
    a = step_bicycle(ego, 7.0, -3.0, P, DT)
    b = step_bicycle(ego, 1.0, -1.0, P, DT)
    for fa, fb in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(fa, fb)
    np.testing.assert_allclose(a.steer, -P.max_steer)
    np.testing.assert_allclose(a.accel, P.max_accel, rtol=1e-5)
    brake = step_bicycle(ego, -9.0, 0.0, P, DT)
    np.testing.assert_allclose(brake.accel, -P.max_brake, rtol=1e-5)


def test_jerk_and_heading_wrap():
    ego = make_ego(0.0, 0.0, np.pi - 0.01, 5.0)
    e1 = step_bicycle(ego, 1.0, 1.0, P, DT)
    e2 = step_bicycle(e1, -1.0, 1.0, P, DT)
    np.testing.assert_allclose(e1.jerk_long, P.max_accel / DT, rtol=1e-4)
    np.testing.assert_allclose(e2.jerk_long, (-P.max_brake - P.max_accel) / DT, rtol=1e-4)
    assert -np.pi <= float(e1.heading) < np.pi
    assert float(e1.heading) < 0.0  # wrapped past pi
    np.testing.assert_allclose(e1.jerk_lat, e1.speed * e1.yaw_rate / DT, rtol=1e-4)


def test_batched_step_matches_single():
    xs = jnp.linspace(-5, 5, 7)
    ego = make_ego(xs, 0.0 * xs, 0.1 * xs, 2.0 + xs * 0)
    out = jax.vmap(lambda e: step_bicycle(e, 0.3, -0.2, P, DT))(ego)
    single = step_bicycle(make_ego(xs[2], 0.0, 0.1 * xs[2], 2.0), 0.3, -0.2, P, DT)
    np.testing.assert_allclose(out.x[2], single.x, rtol=1e-6)


def test_params_reject_bad_values():
    with pytest.raises(ValueError, match="EgoParams.wheelbase"):
        EgoParams(wheelbase=0.0)
    with pytest.raises(ValueError, match="EgoParams.max_steer"):
        EgoParams(max_steer=2.0)
