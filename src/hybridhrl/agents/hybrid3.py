"""Three-layer HybridHRL (paper §III-B): behavior Q^b(s), then trajectory Q^p(s, b) picks
one of the option's candidate waypoints (`control.waypoints`), which the PID layer turns into
(throttle/brake, steering)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.networks import OptionQNetwork, QNetwork
from hybridhrl.agents.spec import (
    AgentSpec,
    Decision,
    ExplorationNoise,
    Layer,
    epsilon_greedy,
    i32,
    option_epsilon_decision,
)
from hybridhrl.control.options import NUM_OPTIONS
from hybridhrl.control.waypoints import (
    default_waypoint,
    margin_argmax,
    nearest_waypoint,
    rule_waypoint,
    waypoint_action,
    waypoint_targets,
)


class HybridNets3(eqx.Module):
    behavior: QNetwork
    trajectory: OptionQNetwork


class ThreeLayer:
    name = "hybrid3"
    has_options = True
    layers = (Layer("loss_p", "trajectory", "r_p", lambda spec, t: t.waypoint),)

    def init_networks(self, key, spec: AgentSpec) -> HybridNets3:
        kb, kt, _ = jax.random.split(key, 3)
        d, h = spec.obs_size, spec.hidden
        return HybridNets3(behavior=QNetwork(d, NUM_OPTIONS, h, key=kb),
                           trajectory=OptionQNetwork(d, NUM_OPTIONS, spec.num_waypoints, h,
                                                     key=kt))

    def greedy(self, spec: AgentSpec, nets, obs, option) -> Decision:
        zero = i32(0)
        q = nets.trajectory(obs, option)
        waypoint = (margin_argmax(q, default_waypoint(spec.grid), spec.grid.margin)
                    if spec.grid.margin > 0.0 else jnp.argmax(q))
        return Decision(option=i32(option), throttle=zero, steer=zero, waypoint=i32(waypoint))

    def action(self, spec: AgentSpec, d: Decision, env_state, env_params, ctrl):
        """The PID layer tracking the chosen waypoint of the option's candidates."""
        cands = waypoint_targets(spec.scenario, d.option, env_state, env_params, spec.grid, ctrl)
        return waypoint_action(env_state, env_params, cands[d.waypoint], ctrl)

    def output_waypoint(self, d: Decision):
        return d.waypoint

    def rule_decision(self, spec: AgentSpec, option, env_state, env_params, ctrl, key, noisy,
                      noise: ExplorationNoise) -> Decision:
        """The option's own waypoint, Gaussian-noised where `noisy`, snapped to the nearest
        candidate."""
        wp = rule_waypoint(spec.scenario, option, env_state, env_params, spec.grid, ctrl)
        scale = jnp.array([noise.waypoint_lateral, noise.waypoint_lateral, noise.waypoint_speed])
        wp = wp + jnp.where(noisy, 1.0, 0.0) * scale * jax.random.normal(key, (3,))
        cands = waypoint_targets(spec.scenario, option, env_state, env_params, spec.grid, ctrl)
        zero = i32(0)
        return Decision(option=option, throttle=zero, steer=zero,
                        waypoint=nearest_waypoint(cands, wp))

    def epsilon_low(self, spec: AgentSpec, d: Decision, keys, epsilon) -> Decision:
        return Decision(option=d.option, throttle=d.throttle, steer=d.steer,
                        waypoint=epsilon_greedy(keys[0], d.waypoint, spec.num_waypoints, epsilon))

    def epsilon_decision(self, spec: AgentSpec, nets, obs, held, left, keys, epsilon):
        return option_epsilon_decision(self, spec, nets, obs, held, left, keys, epsilon)


ARCHITECTURE = ThreeLayer()
