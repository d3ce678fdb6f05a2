"""Gymnasium environments over the functional env, at the action level of your choice.

    import gymnasium as gym
    import hybridhrl  # registers the ids
    env = gym.make("hybridhrl/LeftTurn-v0", action_level="behavior")
    venv = gym.make_vec("hybridhrl/GoStraight-v0", num_envs=1024,
                        vectorization_mode="vector_entry_point", action_level="discrete")

Action levels (each is one layer of the HybridHRL hierarchy):
  continuous  Box([-1, 1]^2): throttle/brake and steering.
  discrete    Discrete(throttle_bins * steering_bins): index = i_throttle * steering_bins +
              i_steering, bins evenly spaced in [-1, 1].
  behavior    Discrete(2): the option (0 WAIT/FOLLOW, 1 GO/LANE_CHANGE); the built-in
              controller (hybridhrl.control.options.option_action) drives it.
  waypoint    Discrete(2 * K): index = option * K + waypoint, K the waypoint grid size; the
              built-in PID tracks the chosen waypoint of that option's reference path.

Observations are the env's normalized vector (see hybridhrl.env.observation), float32 in
[-OBS_BOUND, OBS_BOUND] (clipped there; the features stay well inside in practice).
`info` holds the event flags, the step signals, the option used and the per-layer hybrid rewards
(`reward_behavior`, `reward_throttle`, `reward_steering`). The reward is the env's scalar
default reward. Flat levels (continuous, discrete) have no option; their per-layer rewards are
computed as if the conservative option were active.

Seeding: `reset(seed=s)` makes PRNGKey(s) the env's key chain; each step splits it. The vector
env gives sub-env i the seed s + i and the same chain, so it matches B single envs step for
step. The vector env resets finished sub-envs in the same step (Gymnasium's SAME_STEP
autoreset mode): `info["final_obs"]` and `info["_final_obs"]` hold the last observation.

Actions are checked at the boundary (`check_actions`): anything but real numbers of the
action space's shape and range (NaN, inf, booleans, complex numbers, strings, None, dicts,
object or ragged arrays) raises ValueError naming the problem.

Pickling: both envs pickle with the standard library's `pickle` (the key chain, the scene
and the settings; the compiled functions are built again on load), so an unpickled env steps
on exactly as the original would.

Processes: `gymnasium.vector.AsyncVectorEnv(..., context="spawn")` or `"forkserver"` work.
A process forked after JAX started (`context="fork"`, Linux's default start method before
Python 3.14) would deadlock in JAX, so an env made there builds without touching JAX and its
first reset() or step() raises RuntimeError (`FORK_MESSAGE`), which AsyncVectorEnv hands to
the parent process; the one in-process vector env, `gym.make_vec(...,
vectorization_mode="vector_entry_point")`, is faster than worker processes anyway.
"""

from __future__ import annotations

import os
import reprlib

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.levels import (
    ACTION_LEVELS,
    OBS_BOUND,
    ActionLevel,
    check_level,
    clip_observation,
)
from hybridhrl.env.params import EnvConfig, default_params
from hybridhrl.env.rewards import hybrid_reward
from hybridhrl.env.wrappers import reset_where_done

__all__ = ["ACTION_LEVELS", "ENV_IDS", "FORK_MESSAGE", "OBS_BOUND", "HybridHRLEnv",
           "HybridHRLVectorEnv", "check_actions", "register_envs"]
ACTION_TOLERANCE = 1e-6  # continuous actions may exceed [-1, 1] by this much (float rounding)
_INFO_FLOAT_KEYS = ("jerk_long", "jerk_lat", "lane_deviation", "min_ttc", "speed", "accel",
                    "steer", "induced_decel")
_INFO_BOOL_KEYS = ("collision", "off_road", "timeout", "success", "stuck", "forced_brake")
_LAYER_KEYS = ("reward_behavior", "reward_throttle", "reward_steering")
# Rows of the vector env's packed per-step outputs (one float32 and one bool matrix, (K, B)).
_VEC_FLOAT_ROWS = ("reward",) + _INFO_FLOAT_KEYS + _LAYER_KEYS + ("option",)
_VEC_BOOL_ROWS = ("terminated", "truncated") + _INFO_BOOL_KEYS

FORK_MESSAGE = (
    "hybridhrl's Gymnasium env cannot run in a process forked after JAX started (JAX is "
    "multithreaded; a forked copy deadlocks): start the workers with spawn or forkserver, "
    "e.g. AsyncVectorEnv(env_fns, context='spawn') or gym.make_vec(..., "
    "vectorization_mode='async', vector_kwargs={'context': 'spawn'}), or use the in-process "
    "vector env (vectorization_mode='vector_entry_point')")
_forked_after_jax = False  # set in a child forked from a process where JAX had started


def _jax_started() -> bool:
    """Whether this process has initialised a JAX backend (True when it cannot tell)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except Exception:  # a private API: when it moves, assume the worst
        return True


def _after_fork_in_child() -> None:
    global _forked_after_jax
    _forked_after_jax = _forked_after_jax or _jax_started()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _short(value) -> str:
    """A short repr for error messages (large batches are elided)."""
    r = reprlib.Repr()
    r.maxlist = r.maxtuple = 8
    r.maxstring = r.maxother = 60
    if isinstance(value, np.ndarray):
        return np.array2string(value, threshold=16, separator=", ")
    return r.repr(value)


def _numeric_array(actions, name: str) -> np.ndarray:
    """`actions` as a numpy array of real numbers (ints or floats); ValueError naming the
    problem for anything else (None, strings, dicts, booleans, complex, object or ragged)."""
    if isinstance(actions, (str, bytes, dict, type(None))):
        raise ValueError(f"{name} {_short(actions)} must be numbers, not "
                         f"{type(actions).__name__}")
    try:
        arr = np.asarray(actions)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{name} {_short(actions)} is not an array of numbers (ragged or "
                         f"mixed nesting: {err})") from None
    kind = arr.dtype.kind
    if kind == "b":
        raise ValueError(f"{name} {_short(actions)} are booleans; give numbers")
    if kind == "c":
        raise ValueError(f"{name} {_short(actions)} are complex numbers; give real numbers")
    if kind not in "iuf":
        raise ValueError(f"{name} {_short(actions)} must be numbers; got an array of dtype "
                         f"{arr.dtype}")
    return arr


def check_actions(actions, space: gym.Space, num_envs: int | None = None) -> np.ndarray:
    """Validated actions as numpy, or ValueError when malformed, NaN or out of range.

    One env (`num_envs` None): an action of `space`'s shape. A batch: `num_envs` of them along
    a leading axis. Box actions come back as float32, Discrete ones as int32 (whole floats are
    accepted as integers). Only real numbers are actions: booleans, complex numbers, strings,
    None, dicts, object and ragged arrays are refused. The messages name the first offending
    sub-env of a batch.
    """
    one = num_envs is None
    shape = space.shape if one else (num_envs, *space.shape)
    name = "action" if one else "actions"

    def first_bad(bad):
        if one:
            return f"action {arr.tolist()}"
        i = int(np.argmax(bad.reshape(num_envs, -1).any(axis=1)))
        return f"actions[{i}] = {arr[i].tolist()}"

    if isinstance(space, gym.spaces.Box):
        arr = _numeric_array(actions, name)
        if arr.dtype.kind != "f":
            arr = arr.astype(np.float64)
        if arr.shape != shape:
            raise ValueError(f"{name} {'has' if one else 'have'} shape {arr.shape}; expected "
                             f"{shape} (throttle/brake, steering)")
        ok = np.abs(arr) <= 1.0 + ACTION_TOLERANCE  # False for NaN as well
        if not ok.all():
            if not np.isfinite(arr).all():
                raise ValueError(f"{first_bad(~np.isfinite(arr))} contains NaN or inf")
            raise ValueError(f"{first_bad(~ok)} is out of range; allowed [-1, 1]")
        return arr.astype(np.float32)
    scalar_int = isinstance(actions, (int, np.integer)) and not isinstance(actions, bool)
    if one and scalar_int and 0 <= actions < space.n:  # the common case, no array work
        return np.int32(actions)
    allowed = f"[0, {space.n - 1}]"
    arr = _numeric_array(actions, name)
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ValueError(f"{name} {_short(actions)} contains NaN or inf; allowed integers in "
                         f"{allowed}")
    whole = arr.dtype.kind == "f" and bool(np.all(np.mod(arr, 1) == 0))
    if arr.shape != shape or not (arr.dtype.kind in "iu" or whole):
        if one:
            raise ValueError(f"action {_short(actions)} must be a single integer in {allowed}")
        raise ValueError(f"actions must be {num_envs} integers in {allowed}, shape {shape}; "
                         f"got shape {arr.shape}, dtype {arr.dtype}")
    ok = (arr >= 0) & (arr < space.n)
    if not ok.all():
        raise ValueError(f"{first_bad(~ok)} is out of range; allowed {allowed}")
    return arr.astype(np.int32)


class _Core:
    """The jitted pure pieces shared by the single and the vector env."""

    def __init__(self, scenario, action_level, max_vehicles, observation, throttle_bins,
                 steering_bins, waypoint_grid, params_overrides):
        check_level(action_level, throttle_bins, steering_bins)
        # Up to the spaces nothing here touches JAX (a forked child may build the env).
        self.env = IntersectionEnv(EnvConfig(scenario=scenario, max_vehicles=max_vehicles,
                                             observation=observation))
        self.scenario = self.env.config.scenario
        self.params = default_params(self.scenario, **params_overrides)
        self.level = action_level
        self.action_level = ActionLevel(self.scenario, action_level, throttle_bins,
                                        steering_bins, waypoint_grid or None)
        self._build()

    _COMPILED = ("reset_fn", "step_fn", "v_reset_fn", "v_step_fn")

    def _build(self) -> None:
        """The jitted functions (none in a process forked after JAX started)."""
        self.forked = _forked_after_jax
        if self.forked:
            return  # JAX would deadlock here; `usable()` raises at the first reset/step
        self.reset_fn = jax.jit(self._reset)
        self.step_fn = jax.jit(self._step)
        self.v_reset_fn = jax.jit(jax.vmap(self._reset))
        # The keys and states are replaced every step: donating them lets XLA write in place.
        self.v_step_fn = jax.jit(self._step_batch, donate_argnums=(0, 1))

    # Pickling (multiprocessing, experiment tools): the jitted functions do not pickle; they
    # are dropped and built again on load, in the loading process.
    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._COMPILED}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._build()

    def usable(self) -> None:
        """RuntimeError (FORK_MESSAGE) in a process forked after JAX started."""
        if self.forked or _forked_after_jax:
            raise RuntimeError(FORK_MESSAGE)

    # ----------------------------------------------------------------- spaces
    def action_space(self) -> gym.Space:
        if self.level == "continuous":
            return gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        return gym.spaces.Discrete(self.action_level.num_actions)

    def observation_space(self) -> gym.Space:
        n = self.env.observation_size
        return gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n,), dtype=np.float32)

    # ----------------------------------------------------------------- pure functions
    def _reset(self, key):
        """key -> (next chain key, obs, state)."""
        key, key_reset = jax.random.split(key)
        obs, state = self.env.reset(key_reset, self.params)
        return key, clip_observation(obs), state

    def _step(self, key, state, action):
        """One transition. Returns (next chain key, obs, state, reward, term, trunc, info)."""
        key, key_step = jax.random.split(key)
        cont, option = self.action_level.decode(action, state, self.params)
        obs, state, reward, term, trunc, info = self.env.step(key_step, state, cont, self.params)
        layers = hybrid_reward(info, option, self.params.reward)
        info = {k: getattr(info, k) for k in _INFO_FLOAT_KEYS + _INFO_BOOL_KEYS}
        info.update({f"reward_{k}": v for k, v in layers.items()})
        info["option"] = option
        return key, clip_observation(obs), state, reward, term, trunc, info

    def _step_batch(self, keys, states, actions):
        """Batched step with SAME_STEP autoreset; resets only the sub-envs that ended.

        Returns (keys, states, obs (2, B, D) float32: [next obs, final obs (0 where the
        episode goes on)], floats (len(_VEC_FLOAT_ROWS), B) float32, bools
        (len(_VEC_BOOL_ROWS), B) bool). Packing keeps the device-to-host copies at three.
        """
        keys, obs, states, reward, term, trunc, info = jax.vmap(self._step)(keys, states, actions)
        done = term | trunc
        final_obs = jnp.where(done[:, None], obs, 0.0)
        keys, obs, states = reset_where_done(
            lambda k, rows: jax.vmap(self._reset)(k), done, keys, (keys, obs, states),
            max(1, -(-keys.shape[0] // 16)))
        info = {**info, "reward": reward, "terminated": term, "truncated": trunc}
        floats = jnp.stack([info[k].astype(jnp.float32) for k in _VEC_FLOAT_ROWS])
        bools = jnp.stack([info[k] for k in _VEC_BOOL_ROWS])
        return keys, states, jnp.stack([obs, final_obs]), floats, bools


def _to_python_info(info) -> dict:
    out = {}
    for k, v in info.items():
        v = np.asarray(v)
        if k in _INFO_BOOL_KEYS:
            out[k] = bool(v)
        elif k == "option":
            out[k] = int(v)
        else:
            out[k] = float(v)
    return out


class HybridHRLEnv(gym.Env):
    """One scenario as a `gymnasium.Env` (numpy in and out)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str = "left_turn", action_level: str = "continuous",
                 render_mode: str | None = None, max_vehicles: int = 12,
                 observation: str = "paper", throttle_bins: int = 9, steering_bins: int = 9,
                 waypoint_grid=None, **params_overrides):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r} is not supported; use 'rgb_array' "
                             "or None")
        self._core = _Core(scenario, action_level, max_vehicles, observation, throttle_bins,
                           steering_bins, waypoint_grid, params_overrides)
        self.render_mode = render_mode
        self.action_space = self._core.action_space()
        self.observation_space = self._core.observation_space()
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / float(
            self._core.params.dt)))}
        self._key = None
        self._state = None

    @property
    def params(self):
        return self._core.params

    @property
    def sim_state(self):
        """The functional env's state (an `EnvState`), for inspection and rendering."""
        return self._state

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._core.usable()
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            chain_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
            self._key = jax.random.PRNGKey(chain_seed)
        self._key, obs, self._state = self._core.reset_fn(self._key)
        return np.asarray(obs), {}

    def step(self, action):
        self._core.usable()
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        act = check_actions(action, self.action_space)
        self._key, obs, self._state, reward, term, trunc, info = self._core.step_fn(
            self._key, self._state, act)
        return (np.asarray(obs), float(reward), bool(term), bool(trunc), _to_python_info(info))

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        from hybridhrl.env.render import render_frame

        return render_frame(self._core.env, self._state, self._core.params)


class HybridHRLVectorEnv(VectorEnv):
    """B copies of a scenario stepped in one jitted, vmapped call (SAME_STEP autoreset)."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, scenario: str = "left_turn",
                 action_level: str = "continuous", render_mode: str | None = None,
                 max_vehicles: int = 12, observation: str = "paper", throttle_bins: int = 9,
                 steering_bins: int = 9, waypoint_grid=None, **params_overrides):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} must be an integer >= 1")
        self._core = _Core(scenario, action_level, max_vehicles, observation, throttle_bins,
                           steering_bins, waypoint_grid, params_overrides)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.single_action_space = self._core.action_space()
        self.single_observation_space = self._core.observation_space()
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self._keys = None
        self._state = None
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        self._core.usable()
        if seed is None:
            seed = int(self._rng.integers(2**31 - 1 - self.num_envs))
        seeds = list(seed) if isinstance(seed, (list, tuple)) else [seed + i for i in
                                                                    range(self.num_envs)]
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed list has {len(seeds)} entries; expected {self.num_envs}")
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        self._keys, obs, self._state = self._core.v_reset_fn(keys)
        return np.asarray(obs), {}

    def step(self, actions):
        self._core.usable()
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        acts = check_actions(actions, self.single_action_space, self.num_envs)
        self._keys, self._state, obs, floats, bools = self._core.v_step_fn(
            self._keys, self._state, acts)
        obs, floats, bools = (np.array(a) for a in jax.device_get((obs, floats, bools)))
        infos = dict(zip(_VEC_FLOAT_ROWS, floats, strict=True))
        infos.update(zip(_VEC_BOOL_ROWS, bools, strict=True))
        reward, term, trunc = infos.pop("reward"), infos.pop("terminated"), infos.pop("truncated")
        infos["option"] = infos["option"].astype(np.int32)
        infos["final_obs"] = obs[1]
        infos["_final_obs"] = term | trunc
        return obs[0], reward, term, trunc, infos

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        from hybridhrl.env.render import render_frame

        return tuple(
            render_frame(self._core.env, jax.tree_util.tree_map(lambda a, i=i: a[i], self._state),
                         self._core.params)
            for i in range(self.num_envs)
        )


from hybridhrl.env.gym_registration import ENV_IDS, register_envs  # noqa: E402,F401
