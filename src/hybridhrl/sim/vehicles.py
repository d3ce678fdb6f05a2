"""Background vehicles in fixed-size arrays with a valid mask."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from hybridhrl.sim.drivers import Drivers
from hybridhrl.sim.fusion import computed_once
from hybridhrl.sim.layout import Layout, pose_on_route


class Vehicles(eqx.Module):
    """Background vehicles of one scene; every array has shape (..., max_vehicles).

    A vehicle lives on a route and is described by its arc length `s` along it.
    Invalid slots are ignored by every computation (their values are arbitrary but finite).
    Each slot carries the driver it drew when its car entered (`driver`).
    """

    route: jnp.ndarray  # int32 route id
    s: jnp.ndarray  # arc length of the vehicle centre along its route [m]
    speed: jnp.ndarray  # [m/s], >= 0
    accel: jnp.ndarray  # last applied acceleration [m/s^2]
    desired_speed: jnp.ndarray  # IDM v0 [m/s]
    length: jnp.ndarray  # [m]
    width: jnp.ndarray  # [m]
    valid: jnp.ndarray  # bool, slot holds a vehicle
    held: jnp.ndarray  # bool, vehicle stands still for the whole episode (a blocker)
    recycle: jnp.ndarray  # bool, slot re-enters at its route start after leaving the scene
    entry_gap: jnp.ndarray  # spacing this slot needs behind the last car to re-enter [m]
    driver: Drivers  # the driver of this slot's car, each field (..., max_vehicles)
    ego_leader: jnp.ndarray  # bool, the ego was this car's nearest leader in the last step


def vehicle_poses(layout: Layout, veh: Vehicles):
    """World pose (x, y, heading) of each slot, each shape (..., max_vehicles)."""
    x, y, heading = pose_on_route(layout.routes, veh.route, veh.s)
    return tuple(computed_once(a, veh.length) for a in (x, y, heading))


def vehicle_velocity(heading, speed):
    """World velocity components (vx, vy) [m/s]."""
    return speed * jnp.cos(heading), speed * jnp.sin(heading)
