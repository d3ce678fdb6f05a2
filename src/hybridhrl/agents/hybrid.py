"""HybridHRL agents (paper §III-B) as `Policy` objects, and their greedy decisions.

Two-layer: behavior Q^b(s) picks an option b; throttle Q^t(s, b) and steering Q^s(s, b) each
pick a bin of evenly spaced values in [-1, 1]. Three-layer: Q^b(s), then trajectory
Q^p(s, b) picks one of the option's candidate waypoints (`agents.waypoints`), which the PID
layer turns into (throttle/brake, steering). An option may be held for N steps
(`option_hold`); the policy state is (held option, steps left).

`AgentSpec` holds the static description (architecture, scenario, bins, waypoint grid);
the networks are a pytree (`HybridNets2`, `HybridNets3`, or `agents.ddqn.DDQNNets`).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.base import NO_OPTION, make_output
from hybridhrl.agents.networks import MeanQ, OptionQNetwork, QNetwork, bin_values
from hybridhrl.agents.options import (
    CONSERVATIVE,
    NUM_OPTIONS,
    PROACTIVE,
    committed,
    option_target_speed,
)
from hybridhrl.agents.pid import ControllerParams
from hybridhrl.agents.rule import option_action
from hybridhrl.agents.waypoints import (
    WaypointGrid,
    num_waypoints,
    waypoint_action,
    waypoint_targets,
)

ARCHITECTURES = ("hybrid2", "hybrid3", "ddqn")


@dataclasses.dataclass(frozen=True)
class AgentSpec:
    """Static description of a learned agent (fixes network shapes)."""

    architecture: str  # 'hybrid2', 'hybrid3' or 'ddqn'
    scenario: str
    obs_size: int
    hidden: tuple = (128, 128)
    throttle_bins: int = 9
    steer_bins: int = 9
    grid: WaypointGrid = WaypointGrid()
    option_hold: int = 1
    # Two-layer only: the conservative option's stopping rule binds the learned throttle
    # (see `decision_action`).
    stopping_rule: bool = False
    # The proactive option's commitment binds the learned speed (see `decision_action`).
    commit_rule: bool = False

    def __post_init__(self):
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"AgentSpec.architecture = {self.architecture!r}; choose one of "
                             f"{list(ARCHITECTURES)}")

    @property
    def num_waypoints(self) -> int:
        return num_waypoints(self.grid)

    @property
    def num_joint(self) -> int:
        return self.throttle_bins * self.steer_bins


class HybridNets2(eqx.Module):
    behavior: QNetwork
    throttle: OptionQNetwork
    steer: OptionQNetwork


class HybridNets3(eqx.Module):
    behavior: QNetwork
    trajectory: OptionQNetwork


def init_networks(key, spec: AgentSpec):
    """Fresh online networks for `spec`."""
    from hybridhrl.agents.ddqn import DDQNNets

    kb, kt, ks = jax.random.split(key, 3)
    d, h = spec.obs_size, spec.hidden
    if spec.architecture == "ddqn":
        return DDQNNets(q=QNetwork(d, spec.num_joint, h, key=kb))
    behavior = QNetwork(d, NUM_OPTIONS, h, key=kb)
    if spec.architecture == "hybrid2":
        return HybridNets2(
            behavior=behavior,
            throttle=OptionQNetwork(d, NUM_OPTIONS, spec.throttle_bins, h, key=kt),
            steer=OptionQNetwork(d, NUM_OPTIONS, spec.steer_bins, h, key=ks),
        )
    return HybridNets3(behavior=behavior,
                       trajectory=OptionQNetwork(d, NUM_OPTIONS, spec.num_waypoints, h, key=kt))


def ensemble_networks(stacked):
    """The networks of K seeds (array leaves with a leading axis K) as one set whose every
    Q-network returns the mean of the K members' Q-values: a greedy policy over it is the
    seeds' ensemble (each layer decides on the averaged Q-values)."""
    fields = dataclasses.fields(stacked)
    return type(stacked)(**{f.name: MeanQ(getattr(stacked, f.name)) for f in fields})


class Decision(eqx.Module):
    """Discrete choices of one step (int32 scalars; 0 where a layer does not exist)."""

    option: jnp.ndarray
    throttle: jnp.ndarray  # throttle bin (two-layer, DDQN)
    steer: jnp.ndarray  # steering bin (two-layer, DDQN)
    waypoint: jnp.ndarray  # waypoint index (three-layer)


def _i32(x):
    return jnp.asarray(x, jnp.int32)


def greedy_option(nets, obs):
    return _i32(jnp.argmax(nets.behavior(obs)))


def greedy_low(spec: AgentSpec, nets, obs, option) -> Decision:
    """Greedy lower-layer choices under `option` (or the flat DDQN's joint action)."""
    zero = _i32(0)
    if spec.architecture == "ddqn":
        j = _i32(jnp.argmax(nets.q(obs)))
        return Decision(option=_i32(NO_OPTION), throttle=j // spec.steer_bins,
                        steer=j % spec.steer_bins, waypoint=zero)
    if spec.architecture == "hybrid2":
        return Decision(option=_i32(option), throttle=_i32(jnp.argmax(nets.throttle(obs, option))),
                        steer=_i32(jnp.argmax(nets.steer(obs, option))), waypoint=zero)
    return Decision(option=_i32(option), throttle=zero, steer=zero,
                    waypoint=_i32(jnp.argmax(nets.trajectory(obs, option))))


def decision_action(spec: AgentSpec, d: Decision, env_state, env_params, ctrl):
    """Continuous action (2,) of a decision; the three-layer agent runs its PID layer.

    With `spec.stopping_rule` (two-layer), the throttle under the conservative option is at
    most the option controller's: WAIT still holds at its stopping point and FOLLOW keeps its
    car-following gap, whatever bin the throttle layer picks (it may brake harder). The
    three-layer agent gets this from its waypoints, whose speeds scale the option's profile.

    With `spec.commit_rule`, while the manoeuvre is `committed` (the left turn between
    WAIT's last reachable stopping point and the far oncoming lane) the learned speed is at
    least the proactive option's: the throttle at least GO's controller's (two-layer), the
    waypoint speed at least GO's profile (three-layer). A committed turn cannot stop short of
    the oncoming lanes, so it must not crawl or stand in them; the behavior layer's WAIT /
    GO choice keeps deciding *when* to enter.
    """
    if spec.architecture == "hybrid3":
        cands = waypoint_targets(spec.scenario, d.option, env_state, env_params, spec.grid)
        wp = cands[d.waypoint]
        if spec.commit_rule:
            v_go = option_target_speed(spec.scenario, PROACTIVE, env_state, env_params)
            v = jnp.where(committed(spec.scenario, env_state, env_params),
                          jnp.maximum(wp[2], v_go), wp[2])
            wp = wp.at[2].set(v)
        return waypoint_action(env_state, env_params, wp, ctrl)
    t = bin_values(spec.throttle_bins)[d.throttle]
    if spec.stopping_rule and spec.architecture == "hybrid2":
        cap = option_action(spec.scenario, CONSERVATIVE, env_state, env_params, ctrl)[0]
        t = jnp.where(d.option == CONSERVATIVE, jnp.minimum(t, cap), t)
    if spec.commit_rule and spec.architecture == "hybrid2":
        floor = option_action(spec.scenario, PROACTIVE, env_state, env_params, ctrl)[0]
        t = jnp.where(committed(spec.scenario, env_state, env_params), jnp.maximum(t, floor), t)
    s = bin_values(spec.steer_bins)[d.steer]
    return jnp.stack([t, s]).astype(jnp.float32)


def hold_option(spec: AgentSpec, held, left, fresh):
    """Apply the N-step option hold: (option to use, steps left after this step, new?)."""
    new = left <= 0
    option = jnp.where(new, fresh, held)
    left = jnp.where(new, spec.option_hold, left) - 1
    return _i32(option), _i32(left), new


class HybridPolicy(eqx.Module):
    """Greedy learned policy (any architecture) behind the common `Policy` interface."""

    nets: eqx.Module
    spec: AgentSpec = eqx.field(static=True)
    ctrl: ControllerParams = ControllerParams()
    name: str = eqx.field(static=True, default="hybrid")
    # The observation mode the networks read (hybridhrl.env.observation); evaluation builds
    # the env with it.
    observation: str = eqx.field(static=True, default="paper")

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return (_i32(0), _i32(0))  # (held option, steps left)

    def act(self, key, policy_state, obs, env_state, env_params):
        del key
        held, left = policy_state
        if self.spec.architecture == "ddqn":
            d = greedy_low(self.spec, self.nets, obs, 0)
            option = _i32(NO_OPTION)
        else:
            option, left, _ = hold_option(self.spec, held, left, greedy_option(self.nets, obs))
            held = option
            d = greedy_low(self.spec, self.nets, obs, option)
        action = decision_action(self.spec, d, env_state, env_params, self.ctrl)
        wp = d.waypoint if self.spec.architecture == "hybrid3" else -1
        return make_output(action, option, wp), (held, left)
