"""Two-layer HybridHRL (paper §III-B): behavior Q^b(s) picks an option b; throttle Q^t(s, b)
and steering Q^s(s, b) each pick a bin of evenly spaced values in [-1, 1]."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.networks import OptionQNetwork, QNetwork, bin_values, nearest_bin
from hybridhrl.agents.spec import (
    AgentSpec,
    Decision,
    ExplorationNoise,
    Layer,
    epsilon_greedy,
    i32,
    option_epsilon_decision,
)
from hybridhrl.control.options import CONSERVATIVE, NUM_OPTIONS, option_action
from hybridhrl.control.pid import bound_steer, limit_throttle


class HybridNets2(eqx.Module):
    behavior: QNetwork
    throttle: OptionQNetwork
    steer: OptionQNetwork


class TwoLayer:
    name = "hybrid2"
    has_options = True
    layers = (Layer("loss_t", "throttle", "r_t", lambda spec, t: t.throttle),
              Layer("loss_s", "steer", "r_s", lambda spec, t: t.steer))

    def init_networks(self, key, spec: AgentSpec) -> HybridNets2:
        kb, kt, ks = jax.random.split(key, 3)
        d, h = spec.obs_size, spec.hidden
        return HybridNets2(
            behavior=QNetwork(d, NUM_OPTIONS, h, key=kb),
            throttle=OptionQNetwork(d, NUM_OPTIONS, spec.throttle_bins, h, key=kt),
            steer=OptionQNetwork(d, NUM_OPTIONS, spec.steer_bins, h, key=ks),
        )

    def greedy(self, spec: AgentSpec, nets, obs, option) -> Decision:
        return Decision(option=i32(option), throttle=i32(jnp.argmax(nets.throttle(obs, option))),
                        steer=i32(jnp.argmax(nets.steer(obs, option))), waypoint=i32(0))

    def action(self, spec: AgentSpec, d: Decision, env_state, env_params, ctrl):
        """(throttle, steering) of the bins. With `spec.stopping_rule` the throttle under the
        conservative option is at most that option's controller's: WAIT still holds at its
        stopping point and FOLLOW keeps its gap, whatever bin is picked (it may brake
        harder). Under the `comfort` controller the throttle bin is the acceleration it
        commands, bounded by the controller's acceleration and jerk limits, and the steering
        bin is bounded by its yaw and lateral acceleration limits (`control.pid`)."""
        t = bin_values(spec.throttle_bins)[d.throttle]
        if spec.stopping_rule:
            cap = option_action(spec.scenario, CONSERVATIVE, env_state, env_params, ctrl)[0]
            t = jnp.where(d.option == CONSERVATIVE, jnp.minimum(t, cap), t)
        s = bin_values(spec.steer_bins)[d.steer]
        if spec.controller != "paper":
            ego, ego_params, dt = env_state.ego, env_params.ego, env_params.dt
            t = limit_throttle(ego, t, ego_params, ctrl, dt)
            s = bound_steer(ego, s, ego_params, ctrl, dt)
        return jnp.stack([t, s]).astype(jnp.float32)

    def output_waypoint(self, d: Decision):
        return i32(-1)

    def rule_decision(self, spec: AgentSpec, option, env_state, env_params, ctrl, key, noisy,
                      noise: ExplorationNoise) -> Decision:
        """The option controller's action, Gaussian-noised where `noisy`, snapped to bins."""
        a = option_action(spec.scenario, option, env_state, env_params, ctrl)
        a = a + jnp.where(noisy, noise.action, 0.0) * jax.random.normal(key, (2,))
        a = jnp.clip(a, -1.0, 1.0)
        return Decision(option=option,
                        throttle=nearest_bin(bin_values(spec.throttle_bins), a[0]),
                        steer=nearest_bin(bin_values(spec.steer_bins), a[1]),
                        waypoint=i32(0))

    def epsilon_low(self, spec: AgentSpec, d: Decision, keys, epsilon) -> Decision:
        return Decision(option=d.option,
                        throttle=epsilon_greedy(keys[0], d.throttle, spec.throttle_bins, epsilon),
                        steer=epsilon_greedy(keys[1], d.steer, spec.steer_bins, epsilon),
                        waypoint=d.waypoint)

    def epsilon_decision(self, spec: AgentSpec, nets, obs, held, left, keys, epsilon):
        return option_epsilon_decision(self, spec, nets, obs, held, left, keys, epsilon)


ARCHITECTURE = TwoLayer()
