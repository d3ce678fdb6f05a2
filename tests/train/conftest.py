"""A tiny training config shared by the loop and checkpoint tests (one compile per session)."""

from __future__ import annotations

import pytest

from hybridhrl.train.config import TrainConfig


def tiny_config(**kw) -> TrainConfig:
    base = dict(scenario="go_straight", agent="hybrid2", num_seeds=2, num_envs=2, total_steps=12,
                chunk_steps=4, replay_capacity=64, batch_size=8, warmup_steps=2,
                target_period=3, network={"hidden": (8,)},
                exploration={"period_episodes": 1})
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="session")
def tiny():
    return tiny_config()
