"""Learned agents behind the common `Policy` interface: the architecture registry, fresh
networks, the greedy policy of trained networks, and seed ensembles.

    spec = AgentSpec("hybrid2", "left_turn", obs_size=24)
    nets = init_networks(key, spec)
    policy = LearnedPolicy(nets=nets, spec=spec)        # greedy; `act` per `agents.base`

An option may be held for N steps (`spec.option_hold`); the policy state is (held option,
steps left). `spec_from_config` reads the agent's shape from a training config dict (what a
checkpoint header holds), so that a policy loads without any training machinery.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx

from hybridhrl.agents import ddqn, hybrid2, hybrid3
from hybridhrl.agents.base import NO_OPTION, make_output
from hybridhrl.agents.names import AGENT_ARCHITECTURE
from hybridhrl.agents.networks import MeanQ
from hybridhrl.agents.spec import AgentSpec, Architecture, greedy_option, hold_option, i32
from hybridhrl.control.pid import ControllerParams
from hybridhrl.control.waypoints import WaypointGrid
from hybridhrl.env.observation import observation_size

REGISTRY: dict[str, Architecture] = {
    m.ARCHITECTURE.name: m.ARCHITECTURE for m in (hybrid2, hybrid3, ddqn)}


def architecture(spec: AgentSpec) -> Architecture:
    return REGISTRY[spec.architecture]


def init_networks(key, spec: AgentSpec):
    """Fresh online networks for `spec`."""
    return architecture(spec).init_networks(key, spec)


def ensemble_networks(stacked):
    """The networks of K seeds (array leaves with a leading axis K) as one set whose every
    Q-network returns the mean of the K members' Q-values: a greedy policy over it is the
    seeds' ensemble (each layer decides on the averaged Q-values)."""
    fields = dataclasses.fields(stacked)
    return type(stacked)(**{f.name: MeanQ(getattr(stacked, f.name)) for f in fields})


def spec_from_config(config: dict) -> AgentSpec:
    """The `AgentSpec` of a training config dict (`TrainConfig.to_dict()`, as checkpoint
    headers hold it)."""
    net = config["network"]
    return AgentSpec(
        architecture=AGENT_ARCHITECTURE[config["agent"]],
        scenario=config["scenario"],
        obs_size=observation_size(config["observation"]),
        hidden=tuple(net["hidden"]),
        throttle_bins=int(net["throttle_bins"]),
        steer_bins=int(net["steer_bins"]),
        grid=WaypointGrid(lateral_offsets=tuple(net["lateral_offsets"]),
                          speed_levels=tuple(net["speed_levels"]), lookahead=net["lookahead"],
                          lookahead_mode=net.get("lookahead_mode", "fixed"),  # older: fixed
                          on_road=bool(net.get("waypoints_on_road", False)),
                          margin=float(net.get("waypoint_margin", 0.0))),  # older: argmax
        option_hold=int(config["option_hold"]),
        option_margin=float(net.get("option_margin", 0.0)),  # older runs: the argmax
        commit=bool(net.get("commit", False)),  # older runs: GO may be left
        stopping_rule=bool(config["stopping_rule"]),
        controller=str(config.get("controller", "paper")),  # older runs: the paper's
    )


class LearnedPolicy(eqx.Module):
    """Greedy learned policy (any architecture) behind the common `Policy` interface."""

    nets: eqx.Module
    spec: AgentSpec = eqx.field(static=True)
    # The controllers it drives with; None: the spec's setting (`AgentSpec.ctrl`). Given only
    # to drive an older world's controllers (the v1 checkpoints' test).
    ctrl: ControllerParams | None = None
    name: str = eqx.field(static=True, default="hybrid")
    # The observation mode the networks read (hybridhrl.env.observation); evaluation builds
    # the env with it.
    observation: str = eqx.field(static=True, default="paper")

    @property
    def controllers(self) -> ControllerParams:
        """The controllers it drives with: `ctrl`, or the spec's setting."""
        return self.spec.ctrl if self.ctrl is None else self.ctrl

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return (i32(0), i32(0))  # (held option, steps left)

    def act(self, key, policy_state, obs, env_state, env_params):
        del key
        arch = architecture(self.spec)
        held, left = policy_state
        if arch.has_options:
            option, left, _ = hold_option(self.spec, held, left,
                                          greedy_option(self.spec, self.nets, obs, held))
            held = option
        else:
            option = i32(NO_OPTION)
        d = arch.greedy(self.spec, self.nets, obs, option)
        action = arch.action(self.spec, d, env_state, env_params, self.controllers)
        return make_output(action, option, arch.output_waypoint(d)), (held, left)
