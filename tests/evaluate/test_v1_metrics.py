"""Behaviour unchanged: in the legacy world and with the v1 option controllers, today's code
reproduces the 500-case metrics the code before the restructure wrote
(tests/evaluate/data/v1_metrics.json, commit f88561f) bit for bit, for the tuned rule of that
time and for two checkpoints trained then."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from hybridhrl.agents.rule import RulePolicy, RuleThresholds
from hybridhrl.control.pid import V1_CONTROLLER
from hybridhrl.env.params import default_params, legacy_world
from hybridhrl.evaluate.harness import evaluate_policy
from hybridhrl.evaluate.policies import load_policy

DATA = Path(__file__).parent / "data"
V1 = json.loads((DATA / "v1_metrics.json").read_text())


def same_metrics(got: dict, want: dict):
    """Every metric the v1 code wrote, exactly (later keys may be added)."""
    assert {k: got[k] for k in want} == want


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["left_turn", "go_straight"])
def test_the_v1_rule_gives_the_v1_metrics(scenario):
    th = RuleThresholds(**V1["v1_thresholds"])
    params = default_params(scenario, **legacy_world(scenario))
    rule = RulePolicy(scenario, th, V1_CONTROLLER, turners=False)  # the v1 rule ignored them
    doc = evaluate_policy(scenario, rule, params=params)
    same_metrics(doc["metrics"], V1[f"rule_{scenario}"])


@pytest.mark.slow
@pytest.mark.parametrize("scenario,agent,seed", [("left_turn", "hybrid2", 1),
                                                 ("go_straight", "hybrid3", 0)])
def test_a_v1_checkpoint_gives_the_v1_metrics(scenario, agent, seed):
    path = DATA / f"v1_smoke_{scenario}_{agent}.ckpt"
    policy = dataclasses.replace(load_policy(str(path), scenario, train_seed=seed),
                                 ctrl=V1_CONTROLLER)
    params = default_params(scenario, **legacy_world(scenario))
    doc = evaluate_policy(scenario, policy, params=params)
    same_metrics(doc["metrics"], V1[f"smoke_{scenario}_{agent}_seed{seed}"])
