"""Kinematic bicycle model of the ego car (reference point: centre of the car)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from hybridhrl._checks import check_range
from hybridhrl.sim.layout import wrap_angle


class EgoParams(eqx.Module):
    """Ego vehicle constants."""

    length: float = 4.5  # [m]
    width: float = 1.8  # [m]
    wheelbase: float = 2.7  # [m]
    rear_to_cg: float = 1.35  # distance from the rear axle to the reference point [m]
    max_steer: float = 0.6  # steering angle at input 1 [rad]
    max_accel: float = 3.0  # acceleration at throttle 1 [m/s^2]
    max_brake: float = 7.0  # deceleration at throttle -1 [m/s^2]
    max_speed: float = 16.0  # [m/s]

    def __check_init__(self):
        for name in ("length", "width", "wheelbase", "max_steer", "max_accel", "max_brake",
                     "max_speed"):
            check_range("EgoParams", name, getattr(self, name), 0.0, low_open=True)
        check_range("EgoParams", "rear_to_cg", self.rear_to_cg, 0.0)
        check_range("EgoParams", "max_steer", self.max_steer, 0.0, 1.5, low_open=True)


class EgoState(eqx.Module):
    """Ego kinematic state; every field has the batch shape (...)."""

    x: jnp.ndarray  # [m]
    y: jnp.ndarray  # [m]
    heading: jnp.ndarray  # [rad]
    speed: jnp.ndarray  # [m/s], >= 0
    accel: jnp.ndarray  # longitudinal acceleration applied in the last step [m/s^2]
    yaw_rate: jnp.ndarray  # [rad/s]
    jerk_long: jnp.ndarray  # d accel / dt over the last step [m/s^3]
    jerk_lat: jnp.ndarray  # d (speed * yaw_rate) / dt over the last step [m/s^3]
    steer: jnp.ndarray  # steering angle applied in the last step [rad]


def make_ego(x, y, heading, speed) -> EgoState:
    """Ego at rest in acceleration and steering."""
    z = jnp.zeros_like(jnp.asarray(x, jnp.float32))
    return EgoState(
        x=jnp.asarray(x, jnp.float32) + z,
        y=jnp.asarray(y, jnp.float32) + z,
        heading=jnp.asarray(heading, jnp.float32) + z,
        speed=jnp.asarray(speed, jnp.float32) + z,
        accel=z,
        yaw_rate=z,
        jerk_long=z,
        jerk_lat=z,
        steer=z,
    )


def throttle_to_accel(throttle, p: EgoParams):
    """Map throttle/brake input in [-1, 1] to a commanded acceleration [m/s^2]."""
    u = jnp.clip(throttle, -1.0, 1.0)
    return jnp.where(u >= 0.0, u * p.max_accel, u * p.max_brake)


def slip_angle(steer, p: EgoParams):
    """Slip angle beta of the reference point for front-wheel angle `steer` [rad]."""
    return jnp.arctan(p.rear_to_cg / p.wheelbase * jnp.tan(steer))


def step_bicycle(ego: EgoState, throttle, steering, p: EgoParams, dt) -> EgoState:
    """Advance the ego by `dt` [s] under inputs in [-1, 1] (values outside are clipped).

    Kinematic bicycle: beta = atan(l_r / L tan(delta)), x' = v cos(psi + beta),
    y' = v sin(psi + beta), psi' = v / l_r sin(beta) (v / L tan(delta) when l_r = 0).
    Speed is kept in [0, max_speed]; no reverse.
    """
    steer = jnp.clip(steering, -1.0, 1.0) * p.max_steer
    acc_cmd = throttle_to_accel(throttle, p)
    v_next = jnp.clip(ego.speed + acc_cmd * dt, 0.0, p.max_speed)
    acc = (v_next - ego.speed) / dt
    v_mid = 0.5 * (ego.speed + v_next)
    beta = slip_angle(steer, p)
    yaw_rate = v_mid * jnp.cos(beta) * jnp.tan(steer) / p.wheelbase
    half_turn = 0.5 * yaw_rate * dt
    # Chord of the arc travelled in dt: exact for constant speed and steering.
    chord = v_mid * dt * jnp.sinc(half_turn / jnp.pi)
    x = ego.x + chord * jnp.cos(ego.heading + half_turn + beta)
    y = ego.y + chord * jnp.sin(ego.heading + half_turn + beta)
    heading = wrap_angle(ego.heading + yaw_rate * dt)
    lat_acc = v_next * yaw_rate
    return EgoState(
        x=x,
        y=y,
        heading=heading,
        speed=v_next,
        accel=acc,
        yaw_rate=yaw_rate,
        jerk_long=(acc - ego.accel) / dt,
        jerk_lat=(lat_acc - ego.speed * ego.yaw_rate) / dt,
        steer=steer,
    )


def turning_radius(steer, p: EgoParams):
    """Closed-form radius of the reference point's circle at constant steering [m]."""
    beta = slip_angle(steer, p)
    return p.wheelbase / (jnp.cos(beta) * jnp.tan(steer))
