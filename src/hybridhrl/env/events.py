"""Per-step events and signals, as separate pure functions of the state."""

from __future__ import annotations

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


EVENT_KEYS = ("collision", "off_road", "timeout", "success")
SIGNAL_KEYS = ("jerk_long", "jerk_lat", "lane_deviation", "min_ttc", "speed", "accel", "steer")
