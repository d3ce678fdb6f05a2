"""Two drivers for demos and tests behind the common `Policy` interface: a rule-free scripted
driver and uniform random actions. Neither is a baseline."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.base import PolicyOutput, make_output
from hybridhrl.env.env import TTC_MARGIN
from hybridhrl.env.observation import time_to_collision
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim.layout import (
    LEFT_TURN,
    SOUTH,
    STRAIGHT_INNER,
    pose_on_route,
    project_to_route,
    route_id,
)
from hybridhrl.sim.vehicles import vehicle_poses, vehicle_velocity

CRUISE_SPEED = {"left_turn": 7.0, "go_straight": 10.0}  # scripted target speed [m/s]
SPEED_GAIN = 0.5  # throttle per m/s of speed error
BRAKE_TTC = 2.5  # [s] the scripted driver brakes fully when any car is closer in time
LOOKAHEAD_MIN = 5.0  # [m] pure-pursuit look-ahead distance, lower bound
LOOKAHEAD_TIME = 0.8  # [s] look-ahead grows with speed


class ScriptedDriver(eqx.Module):
    """A rule-free scripted driver (a demo, not a baseline; it need not succeed).

    It follows its nominal route by pure pursuit (left turn: the turn path; go straight: its
    start lane, or the other lane when its own is blocked), holds a moderate speed, and
    brakes fully whenever the constant-velocity time-to-collision with any car is below
    `BRAKE_TTC`. It reads the privileged state and never judges gaps.
    """

    scenario: str = eqx.field(static=True)
    name: str = eqx.field(static=True, default="scripted")

    def __init__(self, scenario: str, name: str = "scripted"):
        self.scenario = canonical_name(scenario)
        self.name = name

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return ()

    def _route(self, task):
        if self.scenario == "left_turn":
            return jnp.int32(route_id(SOUTH, LEFT_TURN))
        lane = jnp.where(task.blocked_lane == task.start_lane, 1 - task.start_lane,
                         task.start_lane)
        return (route_id(SOUTH, STRAIGHT_INNER) + lane).astype(jnp.int32)

    def act(self, key, policy_state, obs, env_state, env_params) -> tuple[PolicyOutput, tuple]:
        del key, obs  # privileged and deterministic
        p = env_params
        layout = layout_of(p)
        ego, veh = env_state.ego, env_state.vehicles
        rid = self._route(env_state.task)
        s, _, _ = project_to_route(layout.routes, rid, ego.x, ego.y)
        look = LOOKAHEAD_MIN + LOOKAHEAD_TIME * ego.speed
        tx, ty, _ = pose_on_route(layout.routes, rid, s + look)
        alpha = jnp.arctan2(ty - ego.y, tx - ego.x) - ego.heading
        steer = jnp.arctan2(2.0 * p.ego.wheelbase * jnp.sin(alpha), look)
        vx, vy, vh = vehicle_poses(layout, veh)
        vvx, vvy = vehicle_velocity(vh, veh.speed)
        radius = 0.5 * (p.ego.width + veh.width) + TTC_MARGIN
        ttc = time_to_collision(ego.x, ego.y, ego.speed * jnp.cos(ego.heading),
                                ego.speed * jnp.sin(ego.heading), vx, vy, vvx, vvy, radius)
        danger = jnp.any(veh.valid & (ttc < BRAKE_TTC))
        cruise = CRUISE_SPEED[self.scenario]
        throttle = jnp.where(danger, -1.0, jnp.clip(SPEED_GAIN * (cruise - ego.speed), -1, 1))
        action = jnp.stack([throttle, jnp.clip(steer / p.ego.max_steer, -1.0, 1.0)])
        return make_output(action), policy_state


class RandomDriver(eqx.Module):
    """Uniform random actions in [-1, 1]^2 (from the step's key)."""

    name: str = eqx.field(static=True, default="random")

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return ()

    def act(self, key, policy_state, obs, env_state, env_params) -> tuple[PolicyOutput, tuple]:
        del obs, env_state, env_params
        return make_output(jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)), policy_state
