"""Speed work changes no result: in the default world the tuned rule gives, bit for bit, the
500-case metrics and per-episode outcomes pinned in tests/evaluate/data/rule_metrics.json
(the guard of issue 17's speed changes). A change to the world's behaviour updates the file
on purpose, with the reason in its commit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hybridhrl.evaluate.harness import evaluate_policy
from hybridhrl.evaluate.policies import load_policy

PINNED = json.loads((Path(__file__).parent / "data" / "rule_metrics.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["left_turn", "go_straight"])
def test_the_rule_gives_the_pinned_metrics(scenario):
    doc = evaluate_policy(scenario, load_policy("rule", scenario))
    want = PINNED[scenario]
    assert doc["metrics"] == want["metrics"]
    assert doc["records"]["outcome"] == want["outcome"]
    assert doc["records"]["steps"] == want["steps"]
