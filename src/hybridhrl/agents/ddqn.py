"""Flat Double DQN agent (baseline): one Q-network over the joint (throttle x steering) bins.

Joint index j = i_throttle * steer_bins + i_steer. The greedy policy is
`hybrid.HybridPolicy` with an `AgentSpec(architecture='ddqn', ...)`; `make_ddqn_policy` is
a shortcut.
"""

from __future__ import annotations

import equinox as eqx

from hybridhrl.agents.networks import QNetwork


class DDQNNets(eqx.Module):
    q: QNetwork


def joint_index(i_throttle, i_steer, steer_bins: int):
    return i_throttle * steer_bins + i_steer


def make_ddqn_policy(nets: DDQNNets, spec):
    from hybridhrl.agents.hybrid import HybridPolicy

    return HybridPolicy(nets=nets, spec=spec, name="ddqn")
