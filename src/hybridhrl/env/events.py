"""Per-step events and signals: pure functions of the state, and the typed `StepInfo`."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp

from hybridhrl.sim.collision import box_off_road, boxes_overlap


def collides(ego, ego_p, vx, vy, vh, veh):
    """True when the ego box overlaps any valid background vehicle's box."""
    hit = boxes_overlap(ego.x, ego.y, ego.heading, ego_p.length, ego_p.width,
                        vx, vy, vh, veh.length, veh.width)
    return jnp.any(hit & veh.valid)


def off_road(layout, ego, ego_p):
    """True when a corner of the ego box is off the drivable surface."""
    return box_off_road(layout, ego.x, ego.y, ego.heading, ego_p.length, ego_p.width)


class StepInfo(eqx.Module):
    """What one env step reports; every field has the batch shape (...).

    The four outcome flags are exclusive (precedence collision, off-road, success, stuck /
    time limit); `timeout` covers both being stuck and reaching `max_steps`.
    """

    collision: jnp.ndarray  # bool, the ego box overlaps a background car
    off_road: jnp.ndarray  # bool, a corner of the ego box left the drivable surface
    success: jnp.ndarray  # bool, the ego reached its goal lane, aligned
    timeout: jnp.ndarray  # bool, stuck waiting past the limit or max_steps reached
    stuck: jnp.ndarray  # bool, the stuck part of `timeout`
    jerk_long: jnp.ndarray  # ego longitudinal jerk [m/s^3]
    jerk_lat: jnp.ndarray  # ego lateral jerk [m/s^3]
    lane_deviation: jnp.ndarray  # distance of the ego from its lane / path centre [m]
    min_ttc: jnp.ndarray  # smallest time-to-collision with any car [s], capped
    speed: jnp.ndarray  # ego speed [m/s]
    accel: jnp.ndarray  # ego acceleration applied [m/s^2]
    steer: jnp.ndarray  # ego steering angle applied [rad]
    forced_brake: jnp.ndarray  # bool, a car reacting to the ego braked harder than hard_brake
    induced_decel: jnp.ndarray  # hardest braking of a car reacting to the ego [m/s^2], >= 0
    final_obs: jnp.ndarray | None = None  # (..., D) last obs of the episode (AutoReset only)

    def replace(self, **changes) -> StepInfo:
        return dataclasses.replace(self, **changes)


def finish(info: StepInfo, state, induced_decel, params):
    """The step's outcome flags in precedence order (collision, off-road, success, stuck, time
    limit; exclusive) and the forced brake, from `info`'s raw events.

    Args:
      info: `StepInfo` of the new state with the raw events (`IntersectionEnv.observe`).
      state: the new `EnvState` (its `step` and `wait_time` decide the timeouts).
      induced_decel: hardest braking of a car that reacted to the ego in the step [m/s^2],
        >= 0; harder than `params.hard_brake` is a forced brake (a success that forced
        someone into a hard stop is not a safe success); with
        `params.forced_brake_is_collision` (a training world) it is also a collision.

    Returns (info, terminated, truncated): terminated is collision, off-road, success or
    being stuck; truncated is reaching `params.max_steps` otherwise.
    """
    forced_brake = induced_decel > params.hard_brake
    collision = info.collision | (forced_brake & params.forced_brake_is_collision)
    off_road = info.off_road & ~collision
    success = info.success & ~collision & ~off_road
    stuck = (state.wait_time >= params.stuck_limit) & ~collision & ~off_road & ~success
    time_up = (state.step >= params.max_steps) & ~collision & ~off_road & ~success & ~stuck
    info = info.replace(collision=collision, off_road=off_road, success=success,
                        timeout=stuck | time_up, stuck=stuck,
                        forced_brake=forced_brake,
                        induced_decel=induced_decel)
    return info, collision | off_road | success | stuck, time_up

