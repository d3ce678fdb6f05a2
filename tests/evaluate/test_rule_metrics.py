"""Speed work changes no result: in the default world the tuned rule gives, bit for bit, the
500-case metrics and per-episode outcomes pinned in tests/evaluate/data/rule_metrics.json
(the guard of issue 17's speed changes). A change to the world's behaviour updates the file
on purpose, with the reason in its commit. The values are computed at the users' compiler
flags, in a subprocess (tests/optimized.py):

    python tests/evaluate/test_rule_metrics.py --json     # prints them
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

SCENARIOS = ("left_turn", "go_straight")
PINNED = json.loads((Path(__file__).parent / "data" / "rule_metrics.json").read_text())


def rule_results() -> dict:
    """{scenario: {metrics, outcome, steps}} of the tuned rule on the 500 test cases."""
    from hybridhrl.evaluate.harness import evaluate_policy
    from hybridhrl.evaluate.policies import load_policy

    out = {}
    for scenario in SCENARIOS:
        doc = evaluate_policy(scenario, load_policy("rule", scenario))
        out[scenario] = {"metrics": doc["metrics"], "outcome": doc["records"]["outcome"],
                         "steps": doc["records"]["steps"]}
    return out


@pytest.fixture(scope="module")
def results():
    from optimized import at_users_flags

    return at_users_flags(Path(__file__))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_rule_gives_the_pinned_metrics(results, scenario):
    got, want = results[scenario], PINNED[scenario]
    assert got["metrics"] == want["metrics"]
    assert got["outcome"] == want["outcome"]
    assert got["steps"] == want["steps"]


if __name__ == "__main__" and sys.argv[1:] == ["--json"]:
    print(json.dumps(rule_results()))
