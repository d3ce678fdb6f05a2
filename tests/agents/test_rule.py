"""The rule baseline in scripted scenes where the right choice is clear."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents.rule import RulePolicy, RuleThresholds, arrival_time, rule_option
from hybridhrl.control.options import CONSERVATIVE, PROACTIVE
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from scenes import (
    NORTHBOUND,
    ONCOMING_INNER,
    ONCOMING_OUTER,
    base,
    no_cars,
    run_policy,
    with_cars,
    with_ego,
    with_task,
)


def _roll(scenario, state, params, steps):
    env = IntersectionEnv(scenario)
    policy = RulePolicy(scenario)
    return {k: np.asarray(v) for k, v in
            jax.jit(lambda st: run_policy(env, params, st, policy, steps))(state).items()}


def test_arrival_time_closed_form():
    assert float(arrival_time(10.0, 5.0, 5.0)) == pytest.approx(2.0, rel=1e-4)
    # From rest at 2 m/s^2 to 4 m/s: 2 s and 4 m, then 6 m at 4 m/s.
    assert float(arrival_time(10.0, 0.0, 4.0, 2.0)) == pytest.approx(3.5, rel=1e-4)
    assert float(arrival_time(1.0, 0.0, 4.0, 2.0)) == pytest.approx(1.0, rel=1e-4)
    assert float(arrival_time(-3.0, 2.0, 4.0)) == 0.0


# ------------------------------------------------------------------ left turn
def test_left_turn_goes_when_oncoming_cars_are_past():
    _, params, state = base("left_turn")
    state = with_ego(state, 1.75, -25.0, jnp.pi / 2, 5.0)
    state = with_cars(state, [ONCOMING_INNER, ONCOMING_OUTER], [110.0, 105.0], [10.0, 10.0])
    assert int(rule_option("left_turn", state, params)) == PROACTIVE
    rec = _roll("left_turn", state, params, 150)
    assert rec["success"].any() and not rec["collision"].any()
    assert np.all(rec["option"][rec["alive"]] == PROACTIVE)


def test_left_turn_yields_to_an_oncoming_left_turner_the_v1_rule_ignored():
    from hybridhrl.sim.layout import LEFT_TURN, NORTH, ROUTES_PER_ARM

    _, params, state = base("left_turn")
    state = with_ego(state, 1.75, -12.0, jnp.pi / 2, 5.0)
    # a left-turner coming down the inner oncoming lane, about as far from where the two arcs
    # pass as the ego: arrival times there 2.2 s and 1.9 s, well inside the tuned gap
    state = with_cars(state, [NORTH * ROUTES_PER_ARM + LEFT_TURN], [60.0], [8.0])
    th = RuleThresholds()
    assert int(rule_option("left_turn", state, params, th)) == CONSERVATIVE
    assert int(rule_option("left_turn", state, params, th, turners=False)) == PROACTIVE


def test_left_turn_waits_for_a_dense_oncoming_stream():
    _, params, state = base("left_turn")
    state = with_ego(state, 1.75, -22.0, jnp.pi / 2, 5.0)
    s = [75.0, 63.0, 51.0, 39.0, 27.0, 15.0]
    state = with_cars(state, [ONCOMING_INNER] * 6 + [ONCOMING_OUTER] * 6, s + [x - 4 for x in s],
                      [10.0] * 12, recycle=True)
    assert int(rule_option("left_turn", state, params)) == CONSERVATIVE
    rec = _roll("left_turn", state, params, 200)
    assert not rec["collision"][:30].any()  # later, the tuned 1.2 s gap may take a tight one
    assert np.all(rec["option"][:30] == CONSERVATIVE)
    front = rec["y"][:30] + 0.5 * params.ego.length
    assert front.max() < -params.stop_line_gap - 7.0 + 0.6  # held at the stop line (y = -8)


# ------------------------------------------------------------------ go straight
def _blocked_scene(adjacent_cars):
    _, params, state = base("go_straight")
    state = with_task(with_ego(state, 5.25, -40.0, jnp.pi / 2, 6.0), 1, 1)
    blocker_s = params.arm_length - (2 * params.lane_width + params.stop_line_gap) - 2.25
    routes = [NORTHBOUND[1]] + [NORTHBOUND[0]] * len(adjacent_cars)
    s = [blocker_s] + [40.0 + dy for dy, _ in adjacent_cars]
    v = [0.0] + [sp for _, sp in adjacent_cars]
    held = [True] + [False] * len(adjacent_cars)
    return params, with_cars(state, routes, s, v, held=held)


def test_go_straight_changes_lane_past_a_blocker_into_an_empty_lane():
    params, state = _blocked_scene([])
    assert int(rule_option("go_straight", state, params)) == PROACTIVE
    rec = _roll("go_straight", state, params, 200)
    assert rec["success"].any() and not rec["collision"].any() and not rec["off_road"].any()
    # Held: once started, LANE_CHANGE stays until the ego is centred in the target lane.
    alive = rec["alive"]
    first = int(np.argmax(rec["option"] == PROACTIVE))
    centred = int(np.argmax(np.abs(rec["x"] - 1.75) < 0.3))
    assert first < centred
    assert np.all(rec["option"][first:centred] == PROACTIVE)
    assert abs(rec["x"][alive][-1] - 1.75) < 0.3


def test_go_straight_follows_when_the_adjacent_lane_is_full():
    # A platoon alongside the ego: no slot at all.
    params, state = _blocked_scene([(-14.0, 6.0), (-3.0, 6.0), (8.0, 6.0), (19.0, 6.0)])
    assert int(rule_option("go_straight", state, params)) == CONSERVATIVE
    rec = _roll("go_straight", state, params, 150)
    assert not rec["collision"].any() and not rec["off_road"].any()
    assert np.all(rec["option"][:10] == CONSERVATIVE)  # until the platoon opens a slot
    assert np.all(np.abs(rec["x"][:10] - 5.25) < 0.1)  # stayed in its lane meanwhile


def test_go_straight_follows_on_a_free_lane():
    _, params, state = base("go_straight")
    state = with_task(no_cars(with_ego(state, 1.75, -40.0, jnp.pi / 2, 6.0)), 0, -1)
    rec = _roll("go_straight", state, params, 150)
    assert rec["success"].any() and not rec["collision"].any()
    assert np.all(rec["option"][rec["alive"]] == CONSERVATIVE)


def test_rule_policy_jits_and_vmaps_over_scenes():
    for scenario in ("left_turn", "go_straight"):
        env = IntersectionEnv(scenario)
        params = default_params(scenario)
        policy = RulePolicy(scenario, RuleThresholds())
        keys = jax.random.split(jax.random.PRNGKey(3), 4)
        obs, states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)

        def act(k, o, s, policy=policy, params=params):
            ps = policy.init(k, o, s, params)
            return policy.act(k, ps, o, s, params)

        out, ps = jax.jit(jax.vmap(act))(keys, obs, states)
        assert out.action.shape == (4, 2) and out.option.shape == (4,)
        assert np.all(np.asarray(out.waypoint) == -1)
        assert np.all(np.abs(np.asarray(out.action)) <= 1.0)
        assert set(np.asarray(out.option).tolist()) <= {0, 1}


def test_unknown_scenario_is_rejected():
    with pytest.raises(ValueError, match="scenario"):
        RulePolicy("roundabout")


def test_wait_in_box_stopping_point_is_clear_of_the_inner_oncoming_lane():
    from hybridhrl.control.options import wait_stop_points
    from hybridhrl.scenarios.base import layout_of
    from hybridhrl.scenarios.left_turn import EGO_ROUTE, conflict_y
    from hybridhrl.sim.collision import boxes_overlap
    from hybridhrl.sim.layout import pose_on_route

    params = default_params("left_turn")
    layout = layout_of(params)
    s_front = wait_stop_points(layout)[1]
    x, y, h = pose_on_route(layout.routes, jnp.int32(EGO_ROUTE), s_front - 0.5 * params.ego.length)
    # A southbound car in the inner lane anywhere near the conflict point.
    ys = conflict_y(layout, 0) + jnp.linspace(-6.0, 6.0, 25)
    hit = boxes_overlap(x, y, h, params.ego.length, params.ego.width,
                        -0.5 * params.lane_width, ys, -jnp.pi / 2, 4.5, 1.8)
    assert not bool(jnp.any(hit))
