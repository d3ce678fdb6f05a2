"""Behaviour unchanged: in the legacy world and with the v1 option controllers, today's code
reproduces the 500-case metrics the code before the restructure wrote
(tests/evaluate/data/v1_metrics.json, commit f88561f) bit for bit, for the tuned rule of that
time and for two checkpoints trained then. The metrics are computed at the users' compiler
flags, in a subprocess (tests/optimized.py):

    python tests/evaluate/test_v1_metrics.py --json     # prints them
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
V1 = json.loads((DATA / "v1_metrics.json").read_text())
RULES = ("left_turn", "go_straight")
CHECKPOINTS = (("left_turn", "hybrid2", 1), ("go_straight", "hybrid3", 0))


def v1_results() -> dict:
    """{name in v1_metrics.json: metrics} of the v1 rule and the v1 checkpoints today."""
    import dataclasses

    from hybridhrl.agents.rule import RulePolicy, RuleThresholds
    from hybridhrl.control.pid import V1_CONTROLLER
    from hybridhrl.env.params import default_params, legacy_world
    from hybridhrl.evaluate.harness import evaluate_policy
    from hybridhrl.evaluate.policies import load_policy

    out = {}
    for scenario in RULES:
        th = RuleThresholds(**V1["v1_thresholds"])
        rule = RulePolicy(scenario, th, V1_CONTROLLER, turners=False)  # the v1 rule ignored them
        params = default_params(scenario, **legacy_world(scenario))
        out[f"rule_{scenario}"] = evaluate_policy(scenario, rule, params=params)["metrics"]
    for scenario, agent, seed in CHECKPOINTS:
        path = DATA / f"v1_smoke_{scenario}_{agent}.ckpt"
        policy = dataclasses.replace(load_policy(str(path), scenario, train_seed=seed),
                                     ctrl=V1_CONTROLLER)
        params = default_params(scenario, **legacy_world(scenario))
        doc = evaluate_policy(scenario, policy, params=params)
        out[f"smoke_{scenario}_{agent}_seed{seed}"] = doc["metrics"]
    return out


@pytest.fixture(scope="module")
def results():
    from optimized import at_users_flags

    return at_users_flags(Path(__file__))


def same_metrics(got: dict, want: dict):
    """Every metric the v1 code wrote, exactly (later keys may be added)."""
    assert {k: got[k] for k in want} == want


@pytest.mark.slow
@pytest.mark.parametrize("scenario", RULES)
def test_the_v1_rule_gives_the_v1_metrics(results, scenario):
    same_metrics(results[f"rule_{scenario}"], V1[f"rule_{scenario}"])


@pytest.mark.slow
@pytest.mark.parametrize("scenario,agent,seed", CHECKPOINTS)
def test_a_v1_checkpoint_gives_the_v1_metrics(results, scenario, agent, seed):
    name = f"smoke_{scenario}_{agent}_seed{seed}"
    same_metrics(results[name], V1[name])


if __name__ == "__main__" and sys.argv[1:] == ["--json"]:
    print(json.dumps(v1_results()))
