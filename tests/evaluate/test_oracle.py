"""The solvability oracle on hand-built scenes: one every careful driver can solve, one that
nobody can."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate import oracle
from hybridhrl.evaluate.rollout import case_keys
from hybridhrl.scenarios.base import layout_of
from hybridhrl.sim.layout import EAST, STRAIGHT_INNER, route_id
from scenes import base, no_cars, with_cars


class FixedScene(IntersectionEnv):
    """An env whose every reset is the same hand-built scene."""

    def __init__(self, state):
        super().__init__("left_turn")
        self._state = state

    def reset(self, key, params):
        obs, _ = super().reset(key, params)
        return obs, self._state

    def __hash__(self):
        return id(self)

    def __eq__(self, other):
        return self is other


def outcomes(state, params, switch_steps=(0, 40, 120)):
    env = FixedScene(state)
    switch, rule = oracle.family("left_turn", switch_steps, {"lt_time_gap": (1.0, 2.5)})
    ok_s, f_s = oracle.member_outcomes(env, [p for _, p in switch], params, case_keys(0, 2))
    ok_r, f_r = oracle.member_outcomes(env, [p for _, p in rule], params, case_keys(0, 2))
    return np.concatenate([ok_s, ok_r]), np.concatenate([f_s, f_r])


@pytest.fixture(scope="module")
def left_turn():
    _, params, state = base("left_turn")
    return params, state


def test_an_empty_road_is_solved_by_going_at_once(left_turn):
    params, state = left_turn
    ok, forced = outcomes(no_cars(state), params)
    assert ok[0].all()  # go at step 0
    assert ok.any(axis=0).all() and not forced.any()


def test_a_car_parked_in_the_exit_lane_makes_the_case_unsolvable(left_turn):
    params, state = left_turn
    # A stopped car in the ego's goal lane (the westbound inner exit lane), just past the box:
    # eastern traffic going straight ends there, 9 m into its exit straight.
    layout = layout_of(params)
    through = route_id(EAST, STRAIGHT_INNER)
    s_exit = float(layout.routes.len_entry[through] + layout.routes.len_mid[through]) + 9.0
    blocked = with_cars(no_cars(state), [through], [s_exit], [0.0], held=[True])
    ok, _ = outcomes(blocked, params)
    assert not ok.any()


def test_switch_steps_span_the_episode_but_its_last_100_steps():
    p = default_params("left_turn")
    assert oracle.switch_steps_of(p) == tuple(range(0, int(p.max_steps) - 99, 5))
    assert oracle.switch_steps_of(default_params("left_turn", max_steps=150))[-1] == 50


def test_a_switch_member_waits_then_goes(left_turn):
    params, state = left_turn
    m = oracle.SwitchAt("left_turn", jnp.int32(3))
    ps = m.init(None, None, state, params)
    options = []
    st = state
    for t in range(5):
        out, ps = m.act(jax.random.PRNGKey(t), ps, None, st, params)
        options.append(int(out.option))
        st = st.__class__(**{**st.__dict__, "step": jnp.int32(t + 1)})
    assert options == [0, 0, 0, 1, 1]


def test_solvability_reports_fractions_cases_and_places_a_member_policy():
    import dataclasses

    from hybridhrl.agents.rule import RulePolicy, RuleThresholds

    params = default_params("go_straight", max_steps=120)  # short episodes: a fast test
    grid = {"gs_gap_ahead": (1.0, 10.0), "gs_gap_behind": (3.0,), "gs_behind_time": (0.5,)}
    member = RulePolicy("go_straight", dataclasses.replace(
        RuleThresholds(), gs_gap_ahead=10.0, gs_gap_behind=3.0, gs_behind_time=0.5))
    ticks = []
    res = oracle.solvability("go_straight", params, episodes=12, switch_steps=(0, 60),
                             grid=grid, policy=member, progress=ticks.append)
    assert sum(ticks) == oracle.oracle_rollouts("go_straight", params, (0, 60), grid, True) == 5
    assert res["members"] == 4 and res["episodes"] == 12
    assert 0.0 <= res["solvable_safely"] <= res["solvable"] <= 1.0
    assert res["switch_only_safely"] <= res["solvable_safely"]
    assert len(res["unsolved_cases"]) == round((1 - res["solvable"]) * 12)
    assert len(res["unsafe_cases"]) == round((res["solvable"] - res["solvable_safely"]) * 12)
    assert 0.0 <= res["hard_share"] <= 1.0
    v = res["policy"]  # a member of the family: its safe successes are the oracle's
    assert v["union_solvable_safely"] == res["solvable_safely"]
    assert v["safe_success_where_unsolvable"] in (None, 0.0)
    assert v["safe_success"] <= v["success"]
    assert 0 <= v["brakes"]["episodes"] <= 12  # its forced brakes taken apart
    text = oracle.format_oracle(res, "my-rule")
    assert text.startswith("go_straight: 12 cases, 4 oracle members")
    assert "own lane blocked" in text and "  my-rule: success" in text
