"""gymnax environments over the functional env, at the action level of your choice.

    from hybridhrl.env import gymnax as hgx
    env, env_params = hgx.make("hybridhrl/LeftTurn-v0", action_level="behavior", density=12.0)
    obs, state = env.reset(key_reset, env_params)
    obs, state, reward, done, info = env.step(key_step, state, action, env_params)

The ids are the Gymnasium ones (`hybridhrl/LeftTurn-v0`, `hybridhrl/GoStraight-v0`) and the
keyword options those of `gym.make`: `action_level` ('continuous' by default, 'discrete',
'behavior', 'waypoint'; `hybridhrl.env.levels`), `max_vehicles`, `observation`,
`throttle_bins`, `steering_bins`, `waypoint_grid`, and any `EnvParams` field by its flat or
`group.field` name (`density=12.0`, `forced_brake_is_collision=True`,
`**{"idm.max_accel": 2.0}`). An unknown or out-of-range option is a ValueError naming it.
Two options more than Gymnasium's: `reward_layer` (below) and `action_repeat` (default 1):
each `step` applies the action for that many 0.1 s env steps (the behavior level: the option
is held while its controller drives), sums their rewards undiscounted, and stops at the step
that ends the episode (the later inner steps are masked: state, obs and info stay the ending
step's). The time limit stays in env steps (`max_steps_in_episode`).

gymnax conventions: `step` resets an ended episode in the same call (the returned obs and state
are the new episode's; `info["terminated"]`, `info["truncated"]` and the reward are the ended
step's); `reset`/`step` are pure and jit-, vmap- and scan-able (over keys, states and params);
`default_params`, `observation_space(params)`, `action_space(params)`, `num_actions`, `name`;
`env_params.max_steps_in_episode` is the episode limit (`EnvParams.max_steps`).

`step` returns gymnax's classic five values, `done` = terminated or truncated, as the gymnax
release we pin and rejax 0.1.3 expect. The pins (`hybridhrl[rl]`): gymnax 0.0.9 with rejax
0.1.3 on our jax 0.10.2. rejax 0.1.3 unpacks five values from `env.step` (its PPO's
`collect_trajectories`, its `evaluate`); gymnax 1.0.1 and 1.1.0 return six, and both also
require gymnasium < 1.4 against our gymnasium 1.4.0 (and gymnax 1.0.0 requires jax < 0.7), so
0.0.9 is the one release that installs beside our pins and that rejax can call. Under a
gymnax >= 1.0, whose `step` applies the time limit itself (`is_truncated`), `step_env` reports
termination alone. rejax treats `done` as the end of the return (no bootstrap through a
timeout); `info["discount"]` and `info["truncated"]` tell the two apart for learners that do.

Reward (`reward_layer`): every level's reward is the env's scalar default reward, as the flat
DDQN and the Gymnasium env have it: a failure costs the same whichever option is active.
Choose a layer's hybrid reward (`hybridhrl.env.rewards.hybrid_reward`) with `reward_layer=`
one of REWARD_LAYERS; beware that the behavior layer's charges a collision to the behavior
layer only while the proactive option is active, so a learner that picks the option every step
can go, switch to the conservative option before the impact and never pay for it (rejax PPO
learned exactly that: docs/experiments.md, "Peer learner"). `info` holds every one of them
(`reward_behavior`, `reward_throttle`, `reward_steering`, `reward_trajectory`,
`reward_default`), the event flags and step signals of the Gymnasium env's info, the option
used, and `discount` (0 where the episode terminated).

Observations are the env's normalized vector clipped to [-OBS_BOUND, OBS_BOUND], as the
Gymnasium env's. The state is the functional env's `EnvState` (`hybridhrl.env.state`).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from gymnax.environments import environment, spaces

from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.gym_registration import ENV_IDS
from hybridhrl.env.levels import OBS_BOUND, ActionLevel, check_level, clip_observation
from hybridhrl.env.params import EnvConfig, EnvParams, default_params
from hybridhrl.env.rewards import hybrid_reward, trajectory_reward
from hybridhrl.env.state import EnvState

REWARD_LAYERS = ("behavior", "throttle", "steering", "trajectory", "default")
LEVEL_REWARD = {"continuous": "default", "discrete": "default", "behavior": "default",
                "waypoint": "default"}
_INFO_KEYS = ("collision", "off_road", "timeout", "success", "stuck", "forced_brake",
              "jerk_long", "jerk_lat", "lane_deviation", "min_ttc", "speed", "accel", "steer",
              "induced_decel")
# gymnax >= 1.0 applies the time limit in `step` and returns six values.
SIX_VALUE_STEP = hasattr(environment.Environment, "is_truncated")


class GymnaxParams(eqx.Module):
    """The gymnax `env_params`: the world's `EnvParams` (every leaf may be an array, for
    `jax.vmap` over worlds)."""

    world: EnvParams

    @property
    def max_steps_in_episode(self):
        """The episode limit [steps] (`world.max_steps`, 60 s at dt 0.1 s by default)."""
        return self.world.max_steps


class HybridHRLGymnax(environment.Environment):
    """One scenario at one action level as a gymnax `Environment` (see the module doc)."""

    def __init__(self, env_id: str, config: EnvConfig, level: ActionLevel,
                 reward_layer: str, overrides: tuple = (), action_repeat: int = 1):
        if reward_layer not in REWARD_LAYERS:
            raise ValueError(f"reward_layer = {reward_layer!r} is not allowed; choose one of "
                             f"{list(REWARD_LAYERS)}")
        if not isinstance(action_repeat, int) or isinstance(action_repeat, bool) \
                or action_repeat < 1:
            raise ValueError(f"action_repeat = {action_repeat!r} must be an integer >= 1")
        self.action_repeat = action_repeat
        self.env_id = env_id
        self.env = IntersectionEnv(config)
        self.level = level
        self.reward_layer = reward_layer
        self.overrides = tuple(sorted(overrides))  # ((EnvParams field, number), ...)
        self._default = default_params(config.scenario, **dict(self.overrides))

    def _key(self):
        return (self.env_id, self.env.config, self.level, self.reward_layer, self.overrides,
                self.action_repeat)

    # Hash and compare by configuration: gymnax jits `step`/`reset` with `self` static.
    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, HybridHRLGymnax) and other._key() == self._key()

    def __repr__(self):
        return (f"HybridHRLGymnax({self.env_id!r}, action_level={self.level.level!r}, "
                f"reward_layer={self.reward_layer!r}, action_repeat={self.action_repeat}, "
                f"{self.env.config!r})")

    @property
    def default_params(self) -> GymnaxParams:
        """The scenario's calibrated world with `make`'s EnvParams options."""
        return GymnaxParams(world=self._default)

    @property
    def name(self) -> str:
        return self.env_id

    @property
    def action_level(self) -> str:
        return self.level.level

    @property
    def num_actions(self) -> int:
        return self.level.num_actions

    def action_space(self, params: GymnaxParams | None = None):
        if self.level.level == "continuous":
            return spaces.Box(-1.0, 1.0, (2,), jnp.float32)
        return spaces.Discrete(self.level.num_actions)

    def observation_space(self, params: GymnaxParams | None = None):
        return spaces.Box(-OBS_BOUND, OBS_BOUND, (self.env.observation_size,), jnp.float32)

    def reset_env(self, key, params: GymnaxParams) -> tuple[jnp.ndarray, EnvState]:
        obs, state = self.env.reset(key, params.world)
        return clip_observation(obs), state

    def step_env(self, key, state: EnvState, action, params: GymnaxParams):
        """One transition without reset: (obs (D,), state, reward, done, info), over
        `action_repeat` env steps (module doc; one key each, split from `key`)."""
        if self.action_repeat == 1:
            return self._env_step(key, state, action, params)
        keys = jax.random.split(key, self.action_repeat)

        def inner(carry, k):
            obs, st, reward, done, info = carry
            new = self._env_step(k, st, action, params)
            keep = lambda n, o: jnp.where(done, o, n)  # noqa: E731 (the ended step's stay)
            obs, st, info = jax.tree_util.tree_map(keep, (new[0], new[1], new[4]),
                                                   (obs, st, info))
            return (obs, st, reward + jnp.where(done, 0.0, new[2]), done | new[3], info), None

        out, _ = jax.lax.scan(inner, self._env_step(keys[0], state, action, params), keys[1:])
        return out

    def _env_step(self, key, state: EnvState, action, params: GymnaxParams):
        """One env step without reset: (obs (D,), state, reward, done, info)."""
        w = params.world
        cont, option = self.level.decode(action, state, w)
        obs, state, reward, term, trunc, info = self.env.step(key, state, cont, w)
        rewards = {f"reward_{k}": v for k, v in hybrid_reward(info, option, w.reward).items()}
        rewards["reward_trajectory"] = trajectory_reward(info, option, w.reward)
        rewards["reward_default"] = reward
        out = {k: getattr(info, k) for k in _INFO_KEYS}
        out.update(rewards, option=option, terminated=term, truncated=trunc,
                   discount=jnp.where(term, 0.0, 1.0).astype(jnp.float32))
        done = term if SIX_VALUE_STEP else term | trunc
        reward = rewards[f"reward_{self.reward_layer}"].astype(jnp.float32)
        return clip_observation(obs), state, reward, done, out

    def is_truncated(self, state: EnvState, params: GymnaxParams):
        """The time limit (gymnax >= 1.0 calls it; the classic `step` does not)."""
        return state.step >= params.world.max_steps


_ENV_OPTIONS = ("action_level", "max_vehicles", "observation", "throttle_bins",
                "steering_bins", "waypoint_grid", "reward_layer", "action_repeat")


def make(env_id: str, **kwargs: Any) -> tuple[HybridHRLGymnax, GymnaxParams]:
    """(env, env_params) of a registered id with `gym.make`'s keyword options (module doc).

    Raises ValueError for an unknown id, action level, reward layer or EnvParams field, or a
    value out of range, naming it."""
    if env_id not in ENV_IDS:
        raise ValueError(f"env_id = {env_id!r} is not a hybridhrl environment; choose one of "
                         f"{list(ENV_IDS)}")
    if "render_mode" in kwargs:
        raise ValueError("render_mode: a gymnax environment does not render; draw its state "
                         "with hybridhrl.env.render.render_frame")
    opts = {k: kwargs.pop(k) for k in _ENV_OPTIONS if k in kwargs}
    level_name = opts.get("action_level", "continuous")
    bins = (opts.get("throttle_bins", 9), opts.get("steering_bins", 9))
    check_level(level_name, *bins)
    scenario = ENV_IDS[env_id]
    config = EnvConfig(scenario=scenario, max_vehicles=opts.get("max_vehicles", 12),
                       observation=opts.get("observation", "paper"))
    level = ActionLevel(scenario, level_name, *bins, opts.get("waypoint_grid"))
    overrides = tuple((name, _one_number(name, value)) for name, value in kwargs.items())
    env = HybridHRLGymnax(env_id, config, level,
                          opts.get("reward_layer", LEVEL_REWARD[level_name]), overrides,
                          opts.get("action_repeat", 1))
    return env, env.default_params


def _one_number(name: str, value):
    """`value` as a Python scalar (the env hashes its options); ValueError for a batch."""
    if isinstance(value, (bool, int, float)):
        return value
    arr = np.asarray(value)
    if arr.ndim == 0 and arr.dtype.kind in "biuf":
        return arr.item()
    raise ValueError(f"{name} = {value!r} must be one number; for a batch of worlds vmap over "
                     "env_params (e.g. env_params.world with array leaves)")


__all__ = ["LEVEL_REWARD", "REWARD_LAYERS", "SIX_VALUE_STEP", "GymnaxParams",
           "HybridHRLGymnax", "make"]
