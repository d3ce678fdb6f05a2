"""The credit-assignment table of DESIGN.md §4, case by case."""

from __future__ import annotations

import jax.numpy as jnp
import pytest

from hybridhrl.control.options import CONSERVATIVE, PROACTIVE
from hybridhrl.env.events import StepInfo
from hybridhrl.env.params import RewardParams
from hybridhrl.env.rewards import default_reward, hybrid_reward, reward_terms, trajectory_reward

W = RewardParams(success_reward=100.0, collision_penalty=50.0, off_road_penalty=30.0,
                 timeout_penalty=20.0, time_penalty=0.2, jerk_limit=10.0, jerk_penalty=0.1,
                 lane_deviation_penalty=0.5, unsafe_ttc=1.5, unsafe_penalty=0.3,
                 forced_brake_penalty=4.0)
T = 0.2  # the time penalty, charged to every layer every step


def info(**kw):
    base = {"collision": False, "off_road": False, "timeout": False, "success": False,
            "stuck": False, "jerk_long": 0.0, "jerk_lat": 0.0, "lane_deviation": 0.0,
            "min_ttc": 10.0, "speed": 0.0, "accel": 0.0, "steer": 0.0, "forced_brake": False,
            "induced_decel": 0.0}
    base.update(kw)
    return StepInfo(**{k: jnp.asarray(v) for k, v in base.items()})


def rewards(option, w=W, **kw):
    r = hybrid_reward(info(**kw), jnp.int32(option), w)
    return {k: float(v) for k, v in r.items()}


def approx(d):
    return {k: pytest.approx(v, abs=1e-5) for k, v in d.items()}


# (event flags, option, expected {behavior, throttle, steering} including the time penalty)
TABLE = [
    ("collision while proactive -> behavior", {"collision": True}, PROACTIVE,
     {"behavior": -T - 50, "throttle": -T, "steering": -T}),
    ("collision while conservative -> throttle", {"collision": True}, CONSERVATIVE,
     {"behavior": -T, "throttle": -T - 50, "steering": -T}),
    ("forced brake while proactive -> behavior", {"forced_brake": True}, PROACTIVE,
     {"behavior": -T - 4, "throttle": -T, "steering": -T}),
    ("forced brake while conservative -> throttle", {"forced_brake": True}, CONSERVATIVE,
     {"behavior": -T, "throttle": -T - 4, "steering": -T}),
    ("timeout while conservative -> behavior", {"timeout": True}, CONSERVATIVE,
     {"behavior": -T - 20, "throttle": -T, "steering": -T}),
    ("timeout while proactive -> throttle", {"timeout": True}, PROACTIVE,
     {"behavior": -T, "throttle": -T - 20, "steering": -T}),
    ("off-road, conservative -> steering", {"off_road": True}, CONSERVATIVE,
     {"behavior": -T, "throttle": -T, "steering": -T - 30}),
    ("off-road, proactive -> steering", {"off_road": True}, PROACTIVE,
     {"behavior": -T, "throttle": -T, "steering": -T - 30}),
    ("lane deviation 2 m -> steering", {"lane_deviation": 2.0}, PROACTIVE,
     {"behavior": -T, "throttle": -T, "steering": -T - 1.0}),
    ("longitudinal jerk over limit -> throttle", {"jerk_long": -12.0}, CONSERVATIVE,
     {"behavior": -T, "throttle": -T - 0.1, "steering": -T}),
    ("lateral jerk over limit -> steering", {"jerk_lat": 11.0}, PROACTIVE,
     {"behavior": -T, "throttle": -T, "steering": -T - 0.1}),
    ("jerk at the limit is not penalized", {"jerk_long": 10.0, "jerk_lat": -10.0}, PROACTIVE,
     {"behavior": -T, "throttle": -T, "steering": -T}),
    ("unsafe TTC -> behavior", {"min_ttc": 1.0}, CONSERVATIVE,
     {"behavior": -T - 0.3, "throttle": -T, "steering": -T}),
    ("plain step: time penalty on every layer", {}, CONSERVATIVE,
     {"behavior": -T, "throttle": -T, "steering": -T}),
    ("success rewards every layer (conservative)", {"success": True}, CONSERVATIVE,
     {"behavior": 100 - T, "throttle": 100 - T, "steering": 100 - T}),
    ("success rewards every layer (proactive)", {"success": True}, PROACTIVE,
     {"behavior": 100 - T, "throttle": 100 - T, "steering": 100 - T}),
]


@pytest.mark.parametrize("name,flags,option,expected", TABLE, ids=[t[0] for t in TABLE])
def test_credit_assignment_table(name, flags, option, expected):
    assert rewards(option, **flags) == approx(expected)


def test_flat_option_counts_as_conservative():
    # The flat DDQN has no option (-1): a collision is charged like a conservative one.
    assert rewards(-1, collision=True) == approx(rewards(CONSERVATIVE, collision=True))


def test_trajectory_reward_takes_every_action_term_once():
    i = info(collision=True, off_road=False, lane_deviation=2.0, jerk_long=12.0, jerk_lat=12.0)
    # conservative collision: throttle term; lane and lateral jerk: steering terms.
    r = float(trajectory_reward(i, jnp.int32(CONSERVATIVE), W))
    assert r == pytest.approx(-T - 50 - 0.1 - 1.0 - 0.1, abs=1e-5)
    s = float(trajectory_reward(info(success=True), jnp.int32(PROACTIVE), W))
    assert s == pytest.approx(100 - T, abs=1e-5)  # time and success counted once


def test_terms_sum_to_layer_rewards_and_batch():
    opts = jnp.array([0, 1, 1])
    i = info(collision=jnp.array([True, True, False]), lane_deviation=jnp.array([0.0, 1.0, 2.0]))
    r = hybrid_reward(i, opts, W)
    terms = reward_terms(i, opts, W)
    for layer in ("behavior", "throttle", "steering"):
        assert r[layer].shape == (3,)
        assert jnp.allclose(r[layer], sum(terms[layer].values()))
    assert jnp.allclose(r["behavior"], jnp.array([-T, -T - 50, -T]))
    assert jnp.allclose(r["throttle"], jnp.array([-T - 50, -T, -T]))


def test_default_reward_matches_its_terms():
    w = W
    i = info(collision=True, lane_deviation=2.0, jerk_long=12.0, min_ttc=1.0, forced_brake=True)
    # -50 collision, -0.2 time, -0.1 jerk, -1.0 lane (0.5 per m), -0.3 unsafe, -4 forced brake
    assert float(default_reward(i, w)) == pytest.approx(-50 - 0.2 - 0.1 - 1.0 - 0.3 - 4,
                                                        abs=1e-5)
    assert float(default_reward(info(success=True), w)) == pytest.approx(100 - 0.2, abs=1e-5)
    assert float(default_reward(info(timeout=True), w)) == pytest.approx(-20 - 0.2, abs=1e-5)
