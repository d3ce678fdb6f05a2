"""Action levels: what one action of each layer of the HybridHRL hierarchy drives.

Shared by the Gymnasium adapter (`hybridhrl.env.gym`) and the gymnax adapter
(`hybridhrl.env.gymnax`), so that both map an action to the functional env's continuous
control the same way, and by policies that act at a level (`hybridhrl.agents.ppo`).

  continuous  (2,) float in [-1, 1]: throttle/brake and steering (clipped).
  discrete    int in [0, throttle_bins * steering_bins): index = i_throttle * steering_bins +
              i_steering, bins evenly spaced in [-1, 1].
  behavior    int in {0, 1}: the option (0 WAIT/FOLLOW, 1 GO/LANE_CHANGE); its built-in
              controller (`hybridhrl.control.options.option_action`) drives.
  waypoint    int in [0, 2 K): index = option * K + waypoint, K the waypoint grid size; the
              built-in PID tracks the chosen waypoint of that option's reference path.

Flat levels (continuous, discrete) have no option: they report the conservative one, so that
the per-layer hybrid rewards are computed as if it were active. Nothing here imports
Gymnasium or gymnax; `decode` is pure (jit- and vmap-able over one scene).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from hybridhrl.control.options import CONSERVATIVE, check_scenario, option_action
from hybridhrl.control.pid import ControllerParams
from hybridhrl.control.waypoints import (
    WaypointGrid,
    num_waypoints,
    waypoint_action,
    waypoint_targets,
)

ACTION_LEVELS = ("continuous", "discrete", "behavior", "waypoint")
OBS_BOUND = 10.0  # observations are clipped to [-OBS_BOUND, OBS_BOUND] at the adapters


def check_level(level, throttle_bins, steering_bins) -> None:
    """ValueError naming the setting for an unknown level or a bad discrete grid."""
    if level not in ACTION_LEVELS:
        raise ValueError(f"action_level = {level!r} is not allowed; choose one of "
                         f"{list(ACTION_LEVELS)}")
    for name, bins in (("throttle_bins", throttle_bins), ("steering_bins", steering_bins)):
        if not isinstance(bins, int) or bins < 2:
            raise ValueError(f"{name} = {bins!r} must be an integer >= 2")


@dataclasses.dataclass(frozen=True)
class ActionLevel:
    """The static mapping of one action level to (continuous action, option).

    Attributes:
      scenario: 'left_turn' or 'go_straight' (the options' controllers depend on it).
      level: one of ACTION_LEVELS.
      throttle_bins, steering_bins: the discrete level's grid (integers >= 2).
      grid: the waypoint level's `WaypointGrid` (None: the default grid; unused elsewhere).
      ctrl: the controllers of the behavior and waypoint levels (None: `ControllerParams()`;
        unused by the flat levels).
    """

    scenario: str
    level: str
    throttle_bins: int = 9
    steering_bins: int = 9
    grid: WaypointGrid | None = None
    ctrl: ControllerParams | None = None

    def __post_init__(self):
        check_level(self.level, self.throttle_bins, self.steering_bins)
        object.__setattr__(self, "scenario", check_scenario(self.scenario))
        if self.level in ("behavior", "waypoint") and self.ctrl is None:
            object.__setattr__(self, "ctrl", ControllerParams())
        if self.level == "waypoint" and self.grid is None:
            object.__setattr__(self, "grid", WaypointGrid())

    @property
    def discrete(self) -> bool:
        """Whether an action is one integer (every level but 'continuous')."""
        return self.level != "continuous"

    @property
    def num_waypoints(self) -> int:
        """K, the waypoint grid's size (waypoint level only)."""
        return num_waypoints(self.grid)

    @property
    def num_actions(self) -> int:
        """Number of discrete actions, or 2 (the action's size) for 'continuous'."""
        if self.level == "continuous":
            return 2
        if self.level == "discrete":
            return self.throttle_bins * self.steering_bins
        if self.level == "behavior":
            return 2
        return 2 * self.num_waypoints

    def decode(self, action, state, params):
        """Level action -> (continuous action (2,) float32 in [-1, 1], option int32).

        `state` is the scene's `EnvState`, `params` its `EnvParams` (the behavior and waypoint
        levels' controllers read both)."""
        if self.level == "continuous":
            return jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0), jnp.int32(CONSERVATIVE)
        if self.level == "discrete":
            ns = self.steering_bins
            a = jnp.asarray(action, jnp.int32)
            throttle = jnp.linspace(-1.0, 1.0, self.throttle_bins)
            steering = jnp.linspace(-1.0, 1.0, ns)
            return jnp.stack([throttle[a // ns], steering[a % ns]]), jnp.int32(CONSERVATIVE)
        if self.level == "behavior":
            option = jnp.asarray(action, jnp.int32)
            cont = option_action(self.scenario, option, state, params, self.ctrl)
            return jnp.asarray(cont, jnp.float32), option
        a = jnp.asarray(action, jnp.int32)
        k = self.num_waypoints
        option = a // k
        targets = waypoint_targets(self.scenario, option, state, params, self.grid, self.ctrl)
        cont = waypoint_action(state, params, targets[a % k], self.ctrl)
        return jnp.asarray(cont, jnp.float32), option


def clip_observation(obs):
    """The adapters' observation: the env's vector clipped to [-OBS_BOUND, OBS_BOUND]."""
    return jnp.clip(obs, -OBS_BOUND, OBS_BOUND)
