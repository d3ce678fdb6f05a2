"""What every learned architecture shares: its static `AgentSpec`, the per-step `Decision`,
the option hold, and the `Architecture` interface each of `hybrid2`, `hybrid3` and `ddqn`
implements (one module per architecture; `agents.learned` holds the registry).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.names import ARCHITECTURES
from hybridhrl.control.options import NUM_OPTIONS, PROACTIVE
from hybridhrl.control.pid import CONTROLLERS, ControllerParams
from hybridhrl.control.waypoints import WaypointGrid, margin_argmax, num_waypoints


@dataclasses.dataclass(frozen=True)
class AgentSpec:
    """Static description of a learned agent (fixes network shapes and the action decoding).

    Attributes:
      architecture: 'hybrid2', 'hybrid3' or 'ddqn'.
      scenario: 'left_turn' or 'go_straight' (the options' controllers depend on it).
      obs_size: length D of the observation vector.
      hidden: hidden widths of every Q-network.
      throttle_bins, steer_bins: evenly spaced control values in [-1, 1] (two-layer, DDQN).
      grid: the three-layer waypoint grid.
      option_hold: N, steps a behavior option is held (N-step option return, paper eq. 4).
      option_margin: at each new decision the greedy behavior layer leaves the option it
        held for another only if that one's Q-value is higher by more than this (0: the
        paper's argmax; `greedy_option`).
      commit: the proactive option (GO), once chosen, is held to the end of the episode: the
        behavior decision becomes one of when to commit (`hold_option`), and every target
        that bootstraps on the behavior layer's choice at s' takes GO there after GO
        (`allowed_options`). Left turn only.
      stopping_rule: two-layer only: under the conservative option the learned throttle is
        capped by that option's controller, so WAIT holds at its stopping point.
      controller: the controller setting the agent drives with (`control.pid.CONTROLLERS`):
        'paper', or 'comfort', under which the options' and the waypoint layer's commands are
        bounded to nuPlan's comfort (acceleration, jerk, yaw and lateral acceleration) and the
        two-layer bins are read as the acceleration and angle they command and bounded the
        same way (`control.pid.limit_throttle`, `control.pid.bound_steer`).
    """

    architecture: str
    scenario: str
    obs_size: int
    hidden: tuple = (128, 128)
    throttle_bins: int = 9
    steer_bins: int = 9
    grid: WaypointGrid = WaypointGrid()
    option_hold: int = 1
    option_margin: float = 0.0
    commit: bool = False
    stopping_rule: bool = False
    controller: str = "paper"

    def __post_init__(self):
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"AgentSpec.architecture = {self.architecture!r}; choose one of "
                             f"{list(ARCHITECTURES)}")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"AgentSpec.controller = {self.controller!r}; choose one of "
                             f"{list(CONTROLLERS)}")
        if self.commit and (self.scenario != "left_turn" or self.architecture == "ddqn"):
            raise ValueError(f"AgentSpec.commit = True applies to the left turn's option "
                             f"agents only (got {self.architecture!r} on {self.scenario!r})")

    @property
    def ctrl(self) -> ControllerParams:
        """The controller setting named by `controller`."""
        return CONTROLLERS[self.controller]

    @property
    def num_waypoints(self) -> int:
        return num_waypoints(self.grid)

    @property
    def num_joint(self) -> int:
        return self.throttle_bins * self.steer_bins


class Decision(eqx.Module):
    """Discrete choices of one step (int32 scalars; 0 where a layer does not exist)."""

    option: Any  # int32 behavior option; -1 (NO_OPTION) for the flat DDQN
    throttle: Any  # int32 throttle bin (two-layer, DDQN)
    steer: Any  # int32 steering bin (two-layer, DDQN)
    waypoint: Any  # int32 waypoint index (three-layer)


def i32(x):
    return jnp.asarray(x, jnp.int32)


def hold_option(spec: AgentSpec, held, left, fresh):
    """Apply the N-step option hold: (option to use, steps left after this step, new?).
    With `spec.commit` a held GO stays (a new decision is still counted every N steps)."""
    new = left <= 0
    locked = spec.commit & (held == PROACTIVE)
    option = jnp.where(new & ~locked, fresh, held)
    left = jnp.where(new, spec.option_hold, left) - 1
    return i32(option), i32(left), new


def allowed_options(spec: AgentSpec, option):
    """Which options the behavior layer may choose after `option` (int, shape (...)): all,
    or with `spec.commit` only GO after GO. Bool, shape (..., NUM_OPTIONS)."""
    option = jnp.asarray(option)
    if not spec.commit:
        return jnp.ones(option.shape + (NUM_OPTIONS,), bool)
    return (option != PROACTIVE)[..., None] | (jnp.arange(NUM_OPTIONS) == PROACTIVE)


def mask_options(spec: AgentSpec, q, option):
    """Behavior Q-values (..., NUM_OPTIONS) with the options `option` rules out at -inf
    (`q` itself without `spec.commit`: nothing is added to the update)."""
    if not spec.commit:
        return q
    return jnp.where(allowed_options(spec, option), q, -jnp.inf)


def epsilon_greedy(key, greedy_index, num_actions: int, epsilon):
    """greedy_index, or a uniform random action with probability epsilon (int32)."""
    k_coin, k_act = jax.random.split(key)
    rand = jax.random.randint(k_act, (), 0, num_actions)
    return jnp.where(jax.random.uniform(k_coin) < epsilon, rand, greedy_index).astype(jnp.int32)


def greedy_option(spec: AgentSpec, nets, obs, held):
    """The behavior layer's greedy option (int32): the argmax of its Q-values, or with
    `spec.option_margin` > 0 the `held` option unless another beats it by more than that."""
    q = nets.behavior(obs)
    if spec.option_margin > 0.0:
        return margin_argmax(q, held, spec.option_margin)
    return i32(jnp.argmax(q))


def option_epsilon_decision(arch, spec: AgentSpec, nets, obs, held, left, keys, epsilon):
    """Epsilon-greedy choice of an architecture with options: the option (with probability
    epsilon a random one, `keys[0]`), held for N steps, then its lower layers, each
    epsilon-greedy (`arch.epsilon_low` with `keys[1:]`). Returns (Decision, held, left, new)."""
    fresh = epsilon_greedy(keys[0], greedy_option(spec, nets, obs, held), NUM_OPTIONS, epsilon)
    option, left, new = hold_option(spec, held, left, fresh)
    d = arch.epsilon_low(spec, arch.greedy(spec, nets, obs, option), keys[1:], epsilon)
    return d, option, left, new


class ExplorationNoise(NamedTuple):
    """Standard deviations of the noise on the rule's lower-layer choice (heuristic
    exploration): continuous controls (units of [-1, 1]) and waypoint position [m] / speed
    [m/s]."""

    action: float
    waypoint_lateral: float
    waypoint_speed: float


@dataclasses.dataclass(frozen=True)
class Layer:
    """One lower-layer Q-network as the learner sees it.

    Attributes:
      loss: name of its loss in the training metrics ('loss_t', ...).
      net: attribute of the networks pytree holding it.
      reward: attribute of the transition holding its reward.
      choice: (spec, transition) -> the action index it took, shape (...).
      conditioned: whether it reads the behavior option (Q(s, b)) or not (Q(s)).
    """

    loss: str
    net: str
    reward: str
    choice: Callable
    conditioned: bool = True


class Architecture(Protocol):
    """A learned architecture: networks, greedy and exploratory choices, action decoding."""

    name: str
    has_options: bool  # a behavior layer Q^b(s) picks options (trained on option returns)
    layers: tuple[Layer, ...]  # the lower layers, in loss order

    def init_networks(self, key, spec: AgentSpec): ...

    def greedy(self, spec: AgentSpec, nets, obs, option) -> Decision: ...

    def action(self, spec: AgentSpec, d: Decision, env_state, env_params, ctrl): ...

    def output_waypoint(self, d: Decision): ...

    def rule_decision(self, spec: AgentSpec, option, env_state, env_params, ctrl, key, noisy,
                      noise: ExplorationNoise) -> Decision: ...

    def epsilon_low(self, spec: AgentSpec, d: Decision, keys, epsilon) -> Decision: ...

    def epsilon_decision(self, spec: AgentSpec, nets, obs, held, left, keys, epsilon):
        """Epsilon-greedy decision (the baselines' exploration), keys (3, 2): (Decision,
        held option, steps left, new option?)."""
        ...
