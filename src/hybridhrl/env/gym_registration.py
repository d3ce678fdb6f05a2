"""Gymnasium id registration without importing the adapter (keeps `import hybridhrl` light)."""

from __future__ import annotations

ENV_IDS = {"hybridhrl/LeftTurn-v0": "left_turn", "hybridhrl/GoStraight-v0": "go_straight"}


def register_envs() -> None:
    """Register `hybridhrl/LeftTurn-v0` and `hybridhrl/GoStraight-v0` (idempotent)."""
    import gymnasium as gym

    for env_id, scenario in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="hybridhrl.env.gym:HybridHRLEnv",
            vector_entry_point="hybridhrl.env.gym:HybridHRLVectorEnv",
            kwargs={"scenario": scenario},
        )
