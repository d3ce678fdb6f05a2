"""The look-ahead planner: its settings refused out of range, the plan family's shape (commit
once, at a decision step, never abort), and its risk estimate (a share of the futures, zero on
an empty road). Small static shapes (2 futures of 2 s, short episodes) keep the compiles short."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridhrl.agents.lookahead import LookaheadParams, LookaheadPlanner, ramp_stop_distance
from hybridhrl.control.options import CONSERVATIVE, PROACTIVE, option_action, wait_stop_gap
from hybridhrl.control.pid import accel_to_throttle
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.rollout import case_keys, rollout
from hybridhrl.scenarios.base import layout_of

EPISODES = 6


def small(scenario, **kw):
    return LookaheadPlanner(scenario, LookaheadParams(**kw), futures=2, horizon=2.0)


@pytest.mark.parametrize(("field", "value"), [("risk_bound", -0.1), ("risk_bound", 1.0),
                                              ("hold_gap", -1.0)])
def test_settings_out_of_range_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        LookaheadParams(**{field: value})


@pytest.mark.parametrize(("field", "value"), [("futures", 0), ("horizon", 0.0),
                                              ("decision_every", 0)])
def test_shape_settings_out_of_range_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        LookaheadPlanner("left_turn", **{field: value})


@pytest.mark.parametrize(("scenario", "steps"), [("left_turn", 200), ("go_straight", 150)])
def test_it_commits_once_at_a_decision_step_and_never_aborts(scenario, steps):
    """The option trace: CONSERVATIVE, then (from a step t with t % decision_every == 0) the
    proactive option; on the left turn GO to the end; on go straight the lane change, then
    FOLLOW to the end (one manoeuvre, not "drive in the other lane")."""
    policy = small(scenario)
    env, params = IntersectionEnv(scenario), default_params(scenario, max_steps=steps)
    _, tr = rollout(env, policy, params, case_keys(3, EPISODES), trajectory=True)
    options, alive = np.asarray(tr.option), np.asarray(tr.alive)
    committed = 0
    for opt in (o[a] for o, a in zip(options, alive, strict=True)):
        changes = np.flatnonzero(np.diff(opt)) + 1
        if not len(changes) and opt[0] == CONSERVATIVE:
            continue
        committed += 1
        first = changes[0] if opt[0] == CONSERVATIVE else 0
        assert first % policy.decision_every == 0
        assert opt[first] == PROACTIVE
        later = changes[changes > first]
        if scenario == "left_turn":
            assert not len(later)  # GO for good
        else:
            assert len(later) <= 1 and np.all(opt[later] == CONSERVATIVE)  # done, then FOLLOW
    assert committed > 0


def test_risk_is_zero_on_an_empty_road_and_a_share_of_the_futures():
    policy = LookaheadPlanner("left_turn", futures=4, horizon=3.0)
    env, params = IntersectionEnv("left_turn"), default_params("left_turn")
    _, state = env.reset(jax.random.PRNGKey(0), params)
    risk = jax.jit(policy.risk)
    r = float(risk(jax.random.PRNGKey(1), state, params))
    assert r in (0.0, 0.25, 0.5, 0.75, 1.0)
    veh = state.vehicles  # no car now and none to come (nothing re-enters)
    empty = dataclasses.replace(state, vehicles=dataclasses.replace(
        veh, valid=jnp.zeros_like(veh.valid), recycle=jnp.zeros_like(veh.recycle)))
    assert float(risk(jax.random.PRNGKey(1), empty, params)) == 0.0


def _ramp_by_steps(speed, accel, jerk, dt=1e-4):
    """Stopping distance with braking growing at `jerk`, integrated in small steps."""
    v, a, d = speed, min(accel, 0.0), 0.0
    while v > 0.0:
        v, d, a = v + a * dt, d + v * dt, a - jerk * dt
    return d


@given(st.floats(0.5, 15.0), st.floats(-6.0, 2.0), st.floats(1.0, 30.0))
@settings(max_examples=25, deadline=None)
def test_ramp_stop_distance_is_the_integrated_stop(speed, accel, jerk):
    got = float(ramp_stop_distance(jnp.float32(speed), jnp.float32(accel), jnp.float32(jerk)))
    assert got == pytest.approx(_ramp_by_steps(speed, accel, jerk), rel=2e-3, abs=2e-3)


def test_ramp_stop_distance_from_steady_speed_in_closed_form():
    """From a steady 8 m/s under 3 m/s^3: stops after t = sqrt(2 v / j), (2/3) v t metres."""
    t = np.sqrt(2 * 8.0 / 3.0)
    assert float(ramp_stop_distance(8.0, 0.0, 3.0)) == pytest.approx(2 / 3 * 8.0 * t, rel=1e-5)


def _left_turn_start(speed):
    env, params = IntersectionEnv("left_turn"), default_params("left_turn")
    _, state = env.reset(jax.random.PRNGKey(0), params)
    ego = dataclasses.replace(state.ego, speed=jnp.float32(speed), accel=jnp.float32(0.0))
    return dataclasses.replace(state, ego=ego), params


def test_a_stop_the_comfort_controller_cannot_make_brakes_harder_and_latches():
    """Fast before the stop line (15 m/s from a steady speed needs 32 m under the comfort
    controller's 3 m/s^3; the stop line is 26 m ahead): WAIT brakes at the constant
    deceleration that stops the car at its stopping point, harder than the comfort controller
    would, and stays stopping; slow, the planner drives the comfort controller's command."""
    policy = small("left_turn")
    fast, params = _left_turn_start(15.0)
    s0 = policy.init(None, None, fast, params)
    out, s1 = policy.act(None, s0, None, fast, params)
    comfort = option_action("left_turn", CONSERVATIVE, fast, params, policy.ctrl)
    gap, usable = wait_stop_gap(layout_of(params), fast.ego, params)
    assert bool(usable) and bool(s1.stopping)
    assert float(out.action[0]) < float(comfort[0])
    want = float(accel_to_throttle(-(15.0**2) / (2 * float(gap)), params.ego))
    assert float(out.action[0]) == pytest.approx(min(want, float(comfort[0])), abs=1e-6)
    slow, _ = _left_turn_start(1.0)
    out, s2 = policy.act(None, s0, None, slow, params)
    assert not bool(s2.stopping)
    np.testing.assert_array_equal(np.asarray(out.action), np.asarray(
        option_action("left_turn", CONSERVATIVE, slow, params, policy.ctrl)))
