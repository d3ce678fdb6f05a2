"""rejax's PQN on the behavior level, one of the peer learners (`train.peer`).

    config = PQNConfig(scenario="left_turn", num_seeds=5)   # or peer.preset_config("pqn", ...)
    summary = peer.run_peer(config, "runs/lt_pqn")

PQN (Gallici et al., 2024, "Simplifying Deep Temporal Difference Learning") is Q-learning
without a replay buffer or a target network: many parallel envs, epsilon-greedy rollouts,
Q(lambda) returns bootstrapped on the online network, a LayerNorm after every hidden layer.
It is the replay-free Q-learner beside the HybridHRL agents' Double DQN: the same kind of
value over the same two options, learned from fresh on-policy rollouts instead of replayed
option transitions. Here: rejax's PQN with the PPO row's rollout (512 envs x 32 steps, 4
minibatches, 4 epochs), rejax's defaults otherwise (lambda 0.9, gamma 0.99, learning rate
3e-4, epsilon 1 -> 0.05 over the first 10 % of the steps), and gradients clipped at norm 10
as the PQN paper does (rejax's default: none). Needs the `rl` extra (gymnax and rejax).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from hybridhrl.agents.ppo import PPOActor
from hybridhrl.train.peer import (
    PeerConfig,
    rejax_options,
)

SMOKE_ROLLOUT = {"num_envs": 32, "num_steps": 32, "num_minibatches": 2,
                 "num_epochs": 2}  # the smoke preset's small program (short compiles)


@dataclasses.dataclass(frozen=True)
class PQNConfig(PeerConfig):
    """One PQN run (`PeerConfig`'s fields, then the algorithm's).

    td_lambda: the Q(lambda) return's lambda; eps_start -> eps_end: epsilon of the rollouts,
      linear over the first exploration_fraction of the steps, then held.
    The network is rejax 0.1.3's PQN network, which it does not let a caller change: two
    hidden dense layers of 64, each followed by LayerNorm and ReLU (`NETWORK_FIXED`).
    """

    agent: ClassVar[str] = "pqn"
    NETWORK_FIXED: ClassVar[dict] = {"hidden": [64, 64], "activation": "relu",
                                     "layer_norm": True}
    NUMBERS: ClassVar[tuple] = ("td_lambda", "eps_start", "eps_end", "exploration_fraction",
                                "max_grad_norm")
    hidden: ClassVar[tuple] = tuple(NETWORK_FIXED["hidden"])

    td_lambda: float = 0.9
    eps_start: float = 1.0
    eps_end: float = 0.05
    exploration_fraction: float = 0.1
    max_grad_norm: float = 10.0

    def __post_init__(self):
        super().__post_init__()
        for name in ("td_lambda", "eps_start", "eps_end", "exploration_fraction"):
            if getattr(self, name) > 1:
                raise ValueError(f"PQNConfig.{name} = {getattr(self, name)!r} must be <= 1")


CONFIG = PQNConfig


def make_algo(config: PQNConfig):
    """rejax's PQN for `config` on the behavior level of the training world."""
    import rejax

    c = config
    return rejax.PQN.create(
        **rejax_options(c), td_lambda=c.td_lambda, eps_start=c.eps_start,
        eps_end=c.eps_end, exploration_fraction=c.exploration_fraction)


def actors_of(ts, config: PQNConfig) -> PPOActor:
    """The Q-networks of rejax's PQN train state `ts` (flax parameters Dense_0..Dense_n,
    LayerNorm_0..LayerNorm_{n-1}; any leading seed axes) as a `PPOActor` with norms."""
    p = ts.q_ts.params["params"]
    n = len(config.hidden)
    dense = [p[f"Dense_{i}"] for i in range(n + 1)]
    norms = tuple((p[f"LayerNorm_{i}"]["scale"], p[f"LayerNorm_{i}"]["bias"]) for i in range(n))
    return PPOActor(kernels=tuple(d["kernel"] for d in dense),
                    biases=tuple(d["bias"] for d in dense), activation="relu", norms=norms)
