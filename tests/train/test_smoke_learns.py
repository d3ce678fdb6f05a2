"""The smoke preset learns something measurable in seconds (after compilation)."""

from __future__ import annotations

import numpy as np
import pytest

from hybridhrl.evaluate.rollout import case_keys
from hybridhrl.train.config import load_preset
from hybridhrl.train.loop import make_train, seed_keys


@pytest.mark.slow
def test_smoke_return_rises_above_untrained_policy():
    config = load_preset("smoke", "go_straight", "hybrid3", num_seeds=2)
    program = make_train(config)
    state = program.init(seed_keys(0, 2))
    cases = case_keys(7, 32)  # fixed held-out cases
    before = program.validate(state.nets, cases)
    for _ in range(config.num_chunks):
        state, metrics = program.chunk(state)
    after = program.validate(state.nets, cases)
    assert int(np.sum(metrics["total_episodes"])) > 0
    assert float(np.mean(after.ret)) > float(np.mean(before.ret)) + 10.0
    success = lambda rec: float(np.mean(np.asarray(rec.outcome) == 0))  # noqa: E731
    assert success(after) >= success(before)
