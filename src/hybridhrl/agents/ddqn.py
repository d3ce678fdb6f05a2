"""Flat Double DQN (baseline): one Q-network over the joint (throttle x steering) bins, no
options. Joint index j = i_throttle * steer_bins + i_steer."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.base import NO_OPTION
from hybridhrl.agents.networks import QNetwork, bin_values
from hybridhrl.agents.spec import (
    AgentSpec,
    Decision,
    ExplorationNoise,
    Layer,
    epsilon_greedy,
    i32,
)


class DDQNNets(eqx.Module):
    q: QNetwork


class FlatDDQN:
    name = "ddqn"
    has_options = False
    layers = (Layer("loss_q", "q", "r",
                    lambda spec, t: t.throttle * spec.steer_bins + t.steer, conditioned=False),)

    def init_networks(self, key, spec: AgentSpec) -> DDQNNets:
        kb, _, _ = jax.random.split(key, 3)
        return DDQNNets(q=QNetwork(spec.obs_size, spec.num_joint, spec.hidden, key=kb))

    def joint(self, spec: AgentSpec, j) -> Decision:
        return Decision(option=i32(NO_OPTION), throttle=i32(j // spec.steer_bins),
                        steer=i32(j % spec.steer_bins), waypoint=i32(0))

    def greedy(self, spec: AgentSpec, nets, obs, option) -> Decision:
        del option
        return self.joint(spec, jnp.argmax(nets.q(obs)))

    def action(self, spec: AgentSpec, d: Decision, env_state, env_params, ctrl):
        t = bin_values(spec.throttle_bins)[d.throttle]
        s = bin_values(spec.steer_bins)[d.steer]
        return jnp.stack([t, s]).astype(jnp.float32)

    def output_waypoint(self, d: Decision):
        return i32(-1)

    def rule_decision(self, spec, option, env_state, env_params, ctrl, key, noisy,
                      noise: ExplorationNoise) -> Decision:
        raise NotImplementedError("the flat DDQN explores epsilon-greedily, never by the rule")

    def epsilon_low(self, spec: AgentSpec, d: Decision, keys, epsilon) -> Decision:
        return d  # no option-conditioned layers: `epsilon_decision` noises the joint action

    def epsilon_decision(self, spec: AgentSpec, nets, obs, held, left, keys, epsilon):
        """A uniformly random joint action with probability epsilon (`keys[0]`), else the
        greedy one; there is no option (held and left pass through)."""
        d = self.greedy(spec, nets, obs, 0)
        j = epsilon_greedy(keys[0], d.throttle * spec.steer_bins + d.steer, spec.num_joint,
                           epsilon)
        return self.joint(spec, j), held, left, jnp.bool_(True)


ARCHITECTURE = FlatDDQN()
