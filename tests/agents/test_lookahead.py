"""The look-ahead planner: its settings refused out of range, the plan family's shape (commit
once, at a decision step, never abort), and its risk estimate (a share of the futures, zero on
an empty road). Small static shapes (2 futures of 2 s, short episodes) keep the compiles short."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents.lookahead import LookaheadParams, LookaheadPlanner
from hybridhrl.control.options import CONSERVATIVE, PROACTIVE
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.rollout import case_keys, rollout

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
