"""The controllers track a straight lane and the left-turn arc on a free road."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents.rule import RulePolicy, RuleThresholds
from hybridhrl.control.pid import (
    CONTROLLERS,
    ControllerParams,
    accel_to_throttle,
    limit_throttle,
    speed_control,
    steer_to_point,
    track_waypoint,
)
from hybridhrl.scenarios.left_turn import EGO_ROUTE
from hybridhrl.sim.bicycle import EgoParams, make_ego
from hybridhrl.sim.layout import make_layout, project_to_route
from scenes import base, no_cars, run_policy, with_ego, with_task

STRAIGHT_BOUND = 0.05  # [m] steady cross-track error on a straight lane (after settling)
ARC_BOUND = 0.35  # [m] largest cross-track error through the left-turn arc


def test_steering_sign_and_saturation():
    p, c = EgoParams(), ControllerParams()
    ego = make_ego(0.0, 0.0, jnp.pi / 2, 5.0)
    assert steer_to_point(ego, -3.0, 10.0, p, c) > 0.0  # point to the left: steer left
    assert steer_to_point(ego, 3.0, 10.0, p, c) < 0.0
    assert abs(float(steer_to_point(ego, 0.0, 10.0, p, c))) < 1e-6
    assert float(steer_to_point(ego, -5.0, -1.0, p, c)) == pytest.approx(1.0)  # behind-left


def test_speed_control_directions_and_limits():
    p, c = EgoParams(), ControllerParams(jerk_limit=1e6)
    slow = make_ego(0.0, 0.0, 0.0, 2.0)
    assert speed_control(slow, 8.0, p, c, 0.1) > 0.0
    assert speed_control(slow, 0.0, p, c, 0.1) < 0.0
    assert float(speed_control(make_ego(0.0, 0.0, 0.0, 0.0), 0.0, p, c, 0.1)) <= 0.0
    assert float(accel_to_throttle(100.0, p)) == 1.0 and float(accel_to_throttle(-100.0, p)) == -1.0
    a = track_waypoint(slow, jnp.array([0.0, 10.0, 5.0]), p, c, 0.1)
    assert a.shape == (2,) and bool(jnp.all(jnp.abs(a) <= 1.0))


def test_tracks_straight_lane_from_an_offset():
    env, params, state = base("go_straight")
    state = with_task(no_cars(with_ego(state, 1.75 + 0.8, -60.0, jnp.pi / 2 + 0.1, 6.0)), 0, -1)
    rec = jax.jit(lambda st: run_policy(env, params, st, RulePolicy("go_straight"), 90))(state)
    alive = np.asarray(rec["alive"])
    x = np.asarray(rec["x"])[alive]
    assert not np.asarray(rec["collision"]).any() and not np.asarray(rec["off_road"]).any()
    assert np.max(np.abs(x[40:] - 1.75)) < STRAIGHT_BOUND  # settled within 4 s
    assert np.max(np.abs(x - 1.75)) < 1.0  # no overshoot beyond the start offset
    assert np.asarray(rec["success"]).any()


def test_tracks_left_turn_arc_on_free_road():
    env, params, state = base("left_turn")
    state = no_cars(with_ego(state, 1.75, -25.0, jnp.pi / 2, 5.0))
    policy = RulePolicy("left_turn", RuleThresholds())
    rec = jax.jit(lambda st: run_policy(env, params, st, policy, 150))(state)
    alive = np.asarray(rec["alive"])
    assert np.asarray(rec["success"]).any()
    assert np.all(np.asarray(rec["option"])[alive] == 1)  # nothing oncoming: GO throughout
    layout = make_layout(params.lane_width, params.arm_length, params.stop_line_gap)
    _, lat, _ = project_to_route(layout.routes, jnp.int32(EGO_ROUTE), rec["x"], rec["y"])
    lat = np.abs(np.asarray(lat))[alive]
    assert lat.max() < ARC_BOUND, lat.max()
    assert not np.asarray(rec["off_road"]).any()


def test_limit_throttle_bounds_the_commanded_acceleration_and_its_change():
    p, c = EgoParams(), CONTROLLERS["comfort"]  # 2.0 m/s^2, 3 m/s^3
    dt = 0.1
    ego = with_fields(make_ego(0.0, 0.0, 0.0, 5.0), accel=jnp.float32(1.0))
    # Full throttle asks 3 m/s^2: from 1.0 it may rise by 0.3 -> 1.3 m/s^2 = 1.3 / 3 input.
    assert float(limit_throttle(ego, jnp.float32(1.0), p, c, dt)) == pytest.approx(1.3 / 3)
    # Full brake asks -7 m/s^2: from 1.0 it may fall by 0.3 -> 0.7 m/s^2.
    assert float(limit_throttle(ego, jnp.float32(-1.0), p, c, dt)) == pytest.approx(0.7 / 3)
    # Inside the band the input passes unchanged (1.1 m/s^2).
    assert float(limit_throttle(ego, jnp.float32(1.1 / 3), p, c, dt)) == pytest.approx(1.1 / 3)
    fast = with_fields(ego, accel=jnp.float32(1.9))
    assert float(limit_throttle(fast, jnp.float32(1.0), p, c, dt)) == pytest.approx(2.0 / 3)


def test_the_paper_controller_is_the_default_and_comfort_tightens_the_speed_loop():
    assert CONTROLLERS["paper"] == ControllerParams()
    p, dt = EgoParams(), 0.1
    ego = make_ego(0.0, 0.0, 0.0, 0.0)
    paper = float(speed_control(ego, 15.0, p, CONTROLLERS["paper"], dt))
    comfort = float(speed_control(ego, 15.0, p, CONTROLLERS["comfort"], dt))
    assert paper == pytest.approx(2.0 / 3)  # jerk 20 m/s^3 over 0.1 s
    assert comfort == pytest.approx(0.3 / 3)  # jerk 3 m/s^3


def with_fields(module, **kw):
    import equinox as eqx

    for name, value in kw.items():
        module = eqx.tree_at(lambda m, n=name: getattr(m, n), module, value)
    return module


def test_bound_steer_limits_yaw_and_lateral_acceleration_and_is_exact_when_inert():
    from hybridhrl.control.pid import bound_steer

    p, dt = EgoParams(), 0.1
    ego = make_ego(0.0, 0.0, 0.0, 10.0)  # straight ahead at 10 m/s, steer 0
    comfort = CONTROLLERS["comfort"]  # 1.5 rad/s^2, 4.0 m/s^2
    # A full left command may move tan(delta) by 1.5 * 2.7 * 0.1 / 10 = 0.0405 in one step.
    got = float(bound_steer(ego, jnp.float32(1.0), p, comfort, dt))
    assert got * p.max_steer == pytest.approx(np.arctan(0.0405), rel=1e-5)
    # Already steering: the curve's lateral acceleration v^2 tan(delta) / L is capped at 4.
    turning = with_fields(ego, steer=jnp.float32(0.3))
    got = float(bound_steer(turning, jnp.float32(1.0), p, comfort, dt))
    assert 10.0**2 * np.tan(got * p.max_steer) / p.wheelbase == pytest.approx(4.0, rel=1e-5)
    # Inside both bounds, and under the paper's (inert) bounds, the input passes bit for bit.
    small = jnp.float32(0.01)
    assert float(bound_steer(ego, small, p, comfort, dt)) == float(small)
    for u in (-1.0, -0.37, 0.0, 0.61, 1.0):
        u = jnp.float32(u)
        assert float(bound_steer(turning, u, p, CONTROLLERS["paper"], dt)) == float(u)
