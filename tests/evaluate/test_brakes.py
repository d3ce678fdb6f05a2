"""Forced brakes taken apart: the probe changes no record, and its first forced-brake moments
are those of the records."""

from __future__ import annotations

import numpy as np
import pytest

from hybridhrl.agents.rule import RulePolicy
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate import brakes
from hybridhrl.evaluate.rollout import case_keys, rollout

CASES = 24  # the rule forces a hard brake in about a quarter of the left-turn cases


@pytest.fixture(scope="module")
def moments():
    env, params = IntersectionEnv("left_turn"), default_params("left_turn")
    policy, keys = RulePolicy("left_turn"), case_keys(episodes=CASES)
    plain, _ = rollout(env, policy, params, keys)
    rec, m = brakes.brake_moments(env, policy, params, keys)
    return plain, rec, m


def test_the_probe_changes_no_record_and_finds_every_forced_brake(moments):
    plain, rec, m = moments
    for field in plain.__dataclass_fields__:
        np.testing.assert_array_equal(np.asarray(getattr(rec, field)),
                                      np.asarray(getattr(plain, field)), err_msg=field)
    forced = np.flatnonzero(np.asarray(rec.forced_brake))
    assert forced.size > 0
    np.testing.assert_array_equal(m["case"], forced)
    # the braking car reacted to the ego on a real route, harder than the limit
    assert np.all((m["route"] >= 0) & (m["route"] < 16)) and np.all(m["ego_speed"] >= 0)
    np.testing.assert_array_less(4.0, m["decel"])
    assert np.all(m["step"] < np.asarray(rec.steps)[forced])


def test_first_forced_takes_each_episodes_first_forced_step():
    probed = {"forced": np.array([[0, 1, 1], [0, 0, 0], [1, 0, 1]], bool),
              "route": np.array([[5, 8, 9], [1, 1, 1], [2, 3, 4]]),
              "step": np.tile(np.arange(3), (3, 1)), "ego_speed": np.zeros((3, 3))}
    alive = np.ones((3, 3), bool)
    m = brakes.first_forced(probed, alive)
    np.testing.assert_array_equal(m["case"], [0, 2])
    np.testing.assert_array_equal(m["route"], [8, 2])
    np.testing.assert_array_equal(m["step"], [1, 0])
    # a "forced brake" after an episode's end (a frozen scene stepped again) is not one
    alive[0, 1:] = False
    m = brakes.first_forced(probed, alive)
    np.testing.assert_array_equal(m["case"], [2])


def test_the_summary_names_the_braking_car_how_hard_and_when():
    m = {"case": np.arange(4), "route": np.array([8, 8, 9, 6]),  # north straight x2, north
         "decel": np.array([4.5, 5.0, 6.0, 4.2]),                   # outer straight, east left
         "step": np.array([10, 20, 30, 40]), "ego_speed": np.array([2.0, 4.0, 6.0, 8.0])}
    s = brakes.summarize_moments(m, dt=0.1)
    assert s["episodes"] == 4 and s["ego_speed"] == pytest.approx(5.0)
    assert s["by_source"] == [("oncoming straight", 0.75), ("from the right left turn", 0.25)]
    assert s["decel"] == pytest.approx(4.75) and s["time"] == pytest.approx(2.5)
    none = brakes.summarize_moments({k: np.array([]) for k in m}, dt=0.1)
    assert none["episodes"] == 0 and none["decel"] is None


def test_the_oracle_prints_a_policys_forced_brakes():
    from hybridhrl.evaluate.oracle import format_oracle

    res = {"scenario": "left_turn", "episodes": 10, "members": 3, "solvable": 1.0,
           "solvable_safely": 0.9, "switch_only_safely": 0.9, "hard_share": None,
           "best_single": {"member": "go at 0", "success": 1.0, "safe_success": 0.8},
           "unsolved_cases": [], "unsafe_cases": [4],
           "policy": {"success": 0.9, "safe_success": 0.7, "failures_solvable_safely": 1.0,
                      "safe_success_where_unsolvable": 0.0, "union_solvable_safely": 0.9,
                      "brakes": {"episodes": 2, "by_source": [("oncoming straight", 1.0)],
                                 "decel": 4.9, "time": 6.0, "ego_speed": 8.5}}}
    assert ("  its 2 forced brakes: oncoming straight 100.0 %; median 4.9 m/s², 6.0 s into the "
            "episode, ego at 8.5 m/s") in format_oracle(res, "lt")
