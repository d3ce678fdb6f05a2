"""rejax's PPO on the behavior level, one of the peer learners (`train.peer`).

    config = PPOConfig(scenario="left_turn", num_seeds=5)   # or peer.preset_config("ppo", ...)
    summary = peer.run_peer(config, "runs/lt_ppo")

rejax's PPO defaults except the rollout's size (`PPOConfig`), in the agents' training world,
one fixed budget per seed (`train.peer`). Needs the `rl` extra (gymnax and rejax).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from hybridhrl.agents.ppo import ACTIVATIONS, PPOActor
from hybridhrl.train.peer import (
    PeerConfig,
    rejax_options,
)

SMOKE_ROLLOUT = {"num_envs": 32, "num_steps": 32, "num_minibatches": 2, "num_epochs": 2,
                 "hidden": (16,)}  # the smoke preset's small program (short compiles)


@dataclasses.dataclass(frozen=True)
class PPOConfig(PeerConfig):
    """One PPO run (`PeerConfig`'s fields, then the algorithm's: rejax's defaults, clip 0.2,
    GAE lambda 0.95, entropy 0.01, value 0.5, no gradient clipping; the network: `hidden`
    dense layers with `activation`, static)."""

    agent: ClassVar[str] = "ppo"
    NUMBERS: ClassVar[tuple] = ("gae_lambda", "clip_eps", "ent_coef", "vf_coef",
                                "max_grad_norm")

    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = math.inf
    hidden: tuple = (64, 64)
    activation: str = "swish"

    def __post_init__(self):
        super().__post_init__()
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"PPOConfig.activation = {self.activation!r} must be one of "
                             f"{sorted(ACTIVATIONS)}")
        object.__setattr__(self, "hidden", tuple(self.hidden))

    def network(self) -> dict:
        return {"hidden": list(self.hidden), "activation": self.activation}


CONFIG = PPOConfig


def make_algo(config: PPOConfig):
    """rejax's PPO for `config` on the behavior level of the training world."""
    import rejax

    c = config
    return rejax.PPO.create(
        **rejax_options(c), gae_lambda=c.gae_lambda, clip_eps=c.clip_eps,
        ent_coef=c.ent_coef, vf_coef=c.vf_coef,
        agent_kwargs={"hidden_layer_sizes": c.hidden, "activation": c.activation})


def actors_of(ts, config: PPOConfig) -> PPOActor:
    """The actors of rejax's PPO train state `ts` (its DiscretePolicy's flax parameters:
    features/Dense_i, action_logits; any leading seed axes) as a `PPOActor`."""
    p = ts.actor_ts.params["params"]
    dense = [p["features"][f"Dense_{i}"] for i in range(len(p["features"]))] + \
        [p["action_logits"]]
    return PPOActor(kernels=tuple(d["kernel"] for d in dense),
                    biases=tuple(d["bias"] for d in dense), activation=config.activation)
