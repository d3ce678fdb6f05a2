"""The functional intersection environment (gymnax-style).

    env = IntersectionEnv(EnvConfig(scenario="left_turn"))
    params = env.default_params
    obs, state = env.reset(key_reset, params)
    obs, state, reward, terminated, truncated, info = env.step(key_step, state, action, params)

`action` is (throttle/brake, steering), each in [-1, 1] (clipped). Both methods are pure and
work under `jax.jit` and `jax.vmap` (over keys, states and params). `step` does not reset;
wrap the env in `hybridhrl.env.wrappers.AutoReset` for that.
"""

from __future__ import annotations

import jax.numpy as jnp

from hybridhrl.env import events
from hybridhrl.env.events import StepInfo
from hybridhrl.env.observation import (
    TTC_MAX,
    build_observation,
    observation_size,
    time_to_collision,
)
from hybridhrl.env.params import EnvConfig, EnvParams, default_params
from hybridhrl.env.rewards import default_reward
from hybridhrl.env.state import EnvState
from hybridhrl.scenarios import get_scenario
from hybridhrl.scenarios.base import layout_of, uses_conflict_gaps
from hybridhrl.sim.bicycle import step_bicycle
from hybridhrl.sim.drivers import EgoPose, pose_history, push_pose
from hybridhrl.sim.layout import Layout
from hybridhrl.sim.signal import arm_signals
from hybridhrl.sim.traffic import ego_induced_decel, reenter, step_traffic
from hybridhrl.sim.vehicles import vehicle_poses, vehicle_velocity

ACTION_SIZE = 2
TTC_MARGIN = 1.0  # [m] added to the half widths to form the TTC collision radius


class IntersectionEnv:
    """One of the paper's scenarios as a pure functional environment."""

    def __init__(self, config: EnvConfig | str | None = None, **config_kwargs):
        if config is None or isinstance(config, str):
            kw = dict(config_kwargs)
            if isinstance(config, str):
                kw["scenario"] = config
            config = EnvConfig(**kw)
        elif config_kwargs:
            raise ValueError("pass either an EnvConfig or keyword settings, not both")
        self.config = config
        self.scenario = get_scenario(config.scenario)

    def __repr__(self):
        return f"IntersectionEnv({self.config!r})"

    # Hash/eq by config so that jit caches are shared between equal envs.
    def __hash__(self):
        return hash(self.config)

    def __eq__(self, other):
        return isinstance(other, IntersectionEnv) and other.config == self.config

    @property
    def default_params(self) -> EnvParams:
        return default_params(self.config.scenario)

    @property
    def observation_size(self) -> int:
        return observation_size(self.config.observation)

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

    # ------------------------------------------------------------------ reset / step
    def reset(self, key, params: EnvParams):
        """Sample an initial scene. Returns (obs (D,), state)."""
        layout = layout_of(params)
        ego, veh, task = self.scenario.init_scene(
            key, layout, params.scene, params.ego, params.traffic, self.config.max_vehicles,
            arm_signals(0.0, params.signal),
        )
        state = EnvState(ego=ego, vehicles=veh, task=task, step=jnp.int32(0),
                         wait_time=jnp.float32(0.0), ego_history=pose_history(ego, params.dt))
        obs, _ = self.observe(layout, state, params)
        return obs, state

    def step(self, key, state: EnvState, action, params: EnvParams):
        """Advance one step of `params.dt` seconds.

        Returns (obs, state, reward, terminated, truncated, info). `terminated` is collision,
        off-road, success or being stuck; `truncated` is reaching `max_steps` otherwise.
        `info` is a `StepInfo`: the event flags (collision, off_road, timeout, success,
        stuck, forced_brake) and the step signals (jerk_long, jerk_lat, lane_deviation,
        min_ttc, speed, accel, steer, induced_decel).
        """
        layout = layout_of(params)
        action = jnp.asarray(action, jnp.float32)
        time = state.step.astype(jnp.float32) * params.dt
        signals = arm_signals(time, params.signal)
        ego = step_bicycle(state.ego, action[0], action[1], params.ego, params.dt)
        seen = push_pose(state.ego_history, state.ego)  # index 0: the ego at the step's start
        veh = step_traffic(layout, state.vehicles, seen, params.ego.length, params.ego.width,
                           signals, params.traffic, params.dt)
        veh = reenter(key, layout, veh, signals, params.traffic,
                      EgoPose(x=ego.x, y=ego.y, heading=ego.heading, speed=ego.speed),
                      params.ego.length, params.ego.width)
        waiting = ego.speed < params.wait_speed
        state = EnvState(
            ego=ego,
            vehicles=veh,
            task=state.task,
            step=state.step + 1,
            wait_time=state.wait_time + jnp.where(waiting, params.dt, 0.0),
            ego_history=seen,
        )
        obs, info = self.observe(layout, state, params)
        info, terminated, time_up = events.finish(info, state, ego_induced_decel(veh), params)
        reward = default_reward(info, params.reward)
        return obs, state, reward, terminated, time_up, info

    # ------------------------------------------------------------------ observation
    def observe(self, layout: Layout, state: EnvState, params: EnvParams, poses=None):
        """Observation vector and the step's `StepInfo` with the raw events (before
        precedence, `events.finish`; timeout and stuck are left False).

        `poses` (x, y, heading), each (N,), are the background cars' poses when another
        simulator gives them (`hybridhrl.sumo`); by default their poses on their routes.
        """
        ego, veh = state.ego, state.vehicles
        vx, vy, vh = vehicle_poses(layout, veh) if poses is None else poses
        vvx, vvy = vehicle_velocity(vh, veh.speed)
        evx, evy = ego.speed * jnp.cos(ego.heading), ego.speed * jnp.sin(ego.heading)
        radius = 0.5 * (params.ego.width + veh.width) + TTC_MARGIN
        ttc_all = time_to_collision(ego.x, ego.y, evx, evy, vx, vy, vvx, vvy, radius)
        idx, present = self.scenario.targets(layout, ego, veh, state.task,
                                             self.config.observation)
        dx, dy = vx[idx] - ego.x, vy[idx] - ego.y
        tgt = {
            "speed": veh.speed[idx],
            "accel": veh.accel[idx],
            "heading": vh[idx],
            "dist": jnp.hypot(dx, dy),
            "ttc": ttc_all[idx],
        }
        if uses_conflict_gaps(self.config.observation):
            tgt["car_gap"], tgt["ego_gap"] = self.scenario.conflict_gaps(layout, ego, veh, idx)
        lane_dev = self.scenario.lane_deviation(layout, ego, state.task)
        obs = build_observation(self.config.observation, ego, state.wait_time, params.stuck_limit,
                                tgt, present)
        no = jnp.bool_(False)
        info = StepInfo(
            collision=events.collides(ego, params.ego, vx, vy, vh, veh),
            off_road=events.off_road(layout, ego, params.ego),
            success=self.scenario.success(layout, ego, params.goal_distance,
                                          params.goal_heading_tol),
            timeout=no,
            stuck=no,
            jerk_long=ego.jerk_long,
            jerk_lat=ego.jerk_lat,
            lane_deviation=lane_dev,
            min_ttc=jnp.min(jnp.where(veh.valid, ttc_all, TTC_MAX)),
            speed=ego.speed,
            accel=ego.accel,
            steer=ego.steer,
            forced_brake=no,
            induced_decel=jnp.float32(0.0),
        )
        return obs, info


def make_env(scenario: str = "left_turn", **config_kwargs):
    """Convenience: (env, default params) for `scenario`."""
    env = IntersectionEnv(EnvConfig(scenario=scenario, **config_kwargs))
    return env, env.default_params


# Re-exported for users who import everything from here.
__all__ = ["ACTION_SIZE", "EnvConfig", "EnvParams", "EnvState", "IntersectionEnv", "make_env"]
