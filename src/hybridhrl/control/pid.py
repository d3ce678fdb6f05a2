"""Low-level controllers: pure-pursuit steering and a proportional speed controller.

Both are stateless pure JAX functions of the ego state and a target, so they serve the rule
baseline and the three-layer agent's bottom layer alike (jit- and vmap-able, one scene).

Steering (pure pursuit on the rear axle): for a target point at distance `l_d` and bearing
`alpha` from the rear axle, the front-wheel angle is `delta = atan(2 L sin(alpha) / l_d)`.
Speed: commanded acceleration `k_p (v_target - v)`, rate-limited to `jerk_limit` and mapped to
the throttle/brake input with the ego's acceleration and braking limits.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from hybridhrl._checks import check_range
from hybridhrl.sim.bicycle import EgoParams, EgoState
from hybridhrl.sim.layout import wrap_angle

MIN_LOOKAHEAD = 1.0  # [m] floor of the pure-pursuit look-ahead distance
STOP_SPEED = 0.1  # [m/s] a target speed at or below this means "stop"
STOP_DECEL = 2.5  # [m/s^2] least braking applied when asked to stop (no creeping to a halt)


class ControllerParams(eqx.Module):
    """Gains of the path and speed controllers, and the options' car-following and merge
    settings (numeric leaves; vmappable). `V1_CONTROLLER` is the setting of the v1 world."""

    lookahead_min: float = 2.0  # look-ahead distance at standstill [m]
    lookahead_time: float = 0.25  # look-ahead grows by speed * this [s]
    speed_gain: float = 1.0  # k_p of the speed loop [1/s]: accel = k_p (v_target - v)
    jerk_limit: float = 20.0  # rate limit of the commanded acceleration [m/s^3]
    # Cap on the commanded acceleration [m/s^2]; at or above the ego's max_accel (3.0) it is
    # inert (the throttle saturates there anyway). The look-ahead planner drives with 2.0.
    accel_limit: float = 10.0
    # Bounds on the steering command from the ego's last steering angle (inert at inf, as
    # the paper's controllers have it): the yaw acceleration it causes [rad/s^2] and the
    # lateral acceleration of the curve it drives [m/s^2] (`bound_steer`).
    yaw_accel_limit: float = float("inf")
    lat_accel_limit: float = float("inf")
    # FOLLOW / LANE_CHANGE stop this far behind their leader [m]: room to pull out past a
    # stopped car (5 m left a car held behind a blocker unable to steer out).
    follow_min_gap: float = 8.0
    # The lane change looks ahead 1.2 s of speed, at least this far [m] and at most 9 m: from
    # standstill it steers out sharply enough to pass a blocker (with 9 m it could not).
    merge_lookahead_min: float = 0.0

    def __check_init__(self):
        check_range("ControllerParams", "lookahead_min", self.lookahead_min, MIN_LOOKAHEAD)
        check_range("ControllerParams", "lookahead_time", self.lookahead_time, 0.0)
        check_range("ControllerParams", "speed_gain", self.speed_gain, 0.0, low_open=True)
        check_range("ControllerParams", "jerk_limit", self.jerk_limit, 0.0, low_open=True)
        check_range("ControllerParams", "accel_limit", self.accel_limit, 0.0, low_open=True)
        check_range("ControllerParams", "yaw_accel_limit", self.yaw_accel_limit, 0.0,
                    low_open=True)
        check_range("ControllerParams", "lat_accel_limit", self.lat_accel_limit, 0.0,
                    low_open=True)
        check_range("ControllerParams", "follow_min_gap", self.follow_min_gap, 0.0)
        check_range("ControllerParams", "merge_lookahead_min", self.merge_lookahead_min, 0.0)


def lookahead_distance(ego: EgoState, ctrl: ControllerParams):
    """Speed-dependent pure-pursuit look-ahead [m]."""
    return ctrl.lookahead_min + ctrl.lookahead_time * ego.speed


def steer_to_point(ego: EgoState, target_x, target_y, ego_params: EgoParams,
                   ctrl: ControllerParams):
    """Pure-pursuit steering input in [-1, 1] towards the point (target_x, target_y) [m]."""
    del ctrl
    rx = ego.x - ego_params.rear_to_cg * jnp.cos(ego.heading)
    ry = ego.y - ego_params.rear_to_cg * jnp.sin(ego.heading)
    dx, dy = target_x - rx, target_y - ry
    ld = jnp.maximum(jnp.hypot(dx, dy), MIN_LOOKAHEAD)
    alpha = wrap_angle(jnp.arctan2(dy, dx) - ego.heading)
    # A target behind the car: steer fully towards its side.
    alpha = jnp.clip(alpha, -0.5 * jnp.pi, 0.5 * jnp.pi)
    delta = jnp.arctan(2.0 * ego_params.wheelbase * jnp.sin(alpha) / ld)
    return jnp.clip(delta / ego_params.max_steer, -1.0, 1.0)


def accel_to_throttle(accel, ego_params: EgoParams):
    """Throttle/brake input in [-1, 1] that commands acceleration `accel` [m/s^2]."""
    u = jnp.where(accel >= 0.0, accel / ego_params.max_accel, accel / ego_params.max_brake)
    return jnp.clip(u, -1.0, 1.0)


def bound_accel(acc, ego: EgoState, ctrl: ControllerParams, dt):
    """Commanded acceleration `acc` [m/s^2] within the controller's bounds: at most
    `jerk_limit * dt` from the ego's last acceleration, and at most `accel_limit`."""
    step = ctrl.jerk_limit * dt
    return jnp.clip(acc, ego.accel - step, jnp.minimum(ego.accel + step, ctrl.accel_limit))


def limit_throttle(ego: EgoState, throttle, ego_params: EgoParams, ctrl: ControllerParams, dt):
    """A throttle/brake input in [-1, 1] read as the acceleration it commands and bounded as
    the speed controller bounds its own (`bound_accel`)."""
    acc = jnp.where(throttle >= 0.0, throttle * ego_params.max_accel,
                    throttle * ego_params.max_brake)
    return accel_to_throttle(bound_accel(acc, ego, ctrl, dt), ego_params)


def bound_steer(ego: EgoState, steering, ego_params: EgoParams, ctrl: ControllerParams, dt):
    """A steering input in [-1, 1] bounded so that the yaw acceleration it causes stays
    under `yaw_accel_limit` and the lateral acceleration of its curve under
    `lat_accel_limit` (kinematic bicycle, slip neglected: yaw rate = v tan(delta) / L, so
    tan(delta) moves at most yaw_accel_limit L dt / v per step and stays under
    lat_accel_limit L / v^2; v at least 1 m/s). Unchanged, bit for bit, where no bound
    binds."""
    wheelbase, v = ego_params.wheelbase, jnp.maximum(ego.speed, 1.0)
    wanted = jnp.tan(jnp.clip(steering, -1.0, 1.0) * ego_params.max_steer)
    step = ctrl.yaw_accel_limit * wheelbase * dt / v
    prev = jnp.tan(ego.steer)
    curve = ctrl.lat_accel_limit * wheelbase / v**2
    bounded = jnp.clip(jnp.clip(wanted, prev - step, prev + step), -curve, curve)
    return jnp.where(bounded == wanted, steering,
                     jnp.arctan(bounded) / ego_params.max_steer)


def speed_control(ego: EgoState, target_speed, ego_params: EgoParams, ctrl: ControllerParams,
                  dt):
    """Throttle/brake input in [-1, 1] driving the speed towards `target_speed` [m/s]."""
    acc = ctrl.speed_gain * (jnp.maximum(target_speed, 0.0) - ego.speed)
    # Asked to stop: brake at least STOP_DECEL instead of decaying exponentially to rest.
    stop = target_speed <= STOP_SPEED
    acc = jnp.where(stop, jnp.minimum(acc, -STOP_DECEL), acc)
    acc = bound_accel(acc, ego, ctrl, dt)
    # Hold the brake at standstill when asked to stop (no creeping from the rate limit).
    acc = jnp.where(stop, jnp.minimum(acc, 0.0), acc)
    return accel_to_throttle(acc, ego_params)


def track_waypoint(ego: EgoState, waypoint, ego_params: EgoParams, ctrl: ControllerParams, dt):
    """Action (2,) = (throttle/brake, steering) towards waypoint (3,) = (x [m], y [m], v [m/s])."""
    waypoint = jnp.asarray(waypoint, jnp.float32)
    throttle = speed_control(ego, waypoint[2], ego_params, ctrl, dt)
    steer = bound_steer(ego, steer_to_point(ego, waypoint[0], waypoint[1], ego_params, ctrl),
                        ego_params, ctrl, dt)
    return jnp.stack([throttle, steer]).astype(jnp.float32)


# The v1 world's option controllers (before the go-straight merge fix of issue 14).
V1_CONTROLLER = ControllerParams(follow_min_gap=5.0, merge_lookahead_min=9.0)

# The named controller settings an agent drives with (`TrainConfig.controller`): the paper's
# (every option's own controller as DESIGN.md §3 has it) and `comfort`, whose commands stay
# inside nuPlan's comfort bounds with a margin: acceleration at most 2.0 m/s^2 changing at
# most 3 m/s^3 (the look-ahead planner's speed loop; docs/experiments.md, Look-ahead
# planner), yaw acceleration at most 1.5 rad/s^2, lateral acceleration at most 4.0 m/s^2
# (nuPlan: 2.40, 4.13, 1.93, 4.89).
CONTROLLERS = {"paper": ControllerParams(),
               "comfort": ControllerParams(accel_limit=2.0, jerk_limit=3.0,
                                           yaw_accel_limit=1.5, lat_accel_limit=4.0)}
