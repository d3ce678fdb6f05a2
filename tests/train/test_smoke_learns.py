"""The smoke preset learns something measurable in seconds (after compilation)."""

from __future__ import annotations

import numpy as np
import pytest

from hybridhrl.train.config import load_preset
from hybridhrl.train.driver import heldout_eval
from hybridhrl.train.loop import make_train, seed_keys


@pytest.mark.slow
def test_smoke_return_rises_above_untrained_policy():
    config = load_preset("smoke", "go_straight", "hybrid3", num_seeds=2)
    trainer = make_train(config)
    state = trainer.init(seed_keys(0, 2))
    before = heldout_eval(trainer, state.nets, 32, 7)  # fixed held-out key
    for _ in range(config.num_chunks):
        state, metrics = trainer.chunk(state)
    after = heldout_eval(trainer, state.nets, 32, 7)
    assert int(np.sum(metrics["total_episodes"])) > 0
    assert float(np.mean(after["ret"])) > float(np.mean(before["ret"])) + 10.0
    assert float(np.mean(after["success"])) >= float(np.mean(before["success"]))
