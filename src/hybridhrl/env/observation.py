"""The paper's observation (§IV-B), role-ordered, normalized, with padding flags.

Layout of the `paper` vector (24 features):
  ego (6):     speed / V_SCALE, accel / A_SCALE, (heading - pi/2) / pi,
               x / LAT_SCALE (lateral offset from the centre), y / LON_SCALE (longitudinal),
               wait_time / stuck_limit
  3 targets x (6), in the scenario's role order (see scenarios/*.py):
               present flag, speed / V_SCALE, accel / A_SCALE,
               (heading - ego heading) / pi, distance to the ego / DIST_SCALE,
               time-to-collision with the ego / TTC_MAX
The `conflict` vector appends, per target, where its path meets the ego's
(`Scenario.conflict_gaps`): the car's and the ego's distance to that point / DIST_SCALE, clipped
to +-CONFLICT_CLIP (30 features). In the left turn these say which oncoming lane a car is in,
which the paper's distance and TTC leave open (the ego meets the far lane later). The
`conflict_time` vector appends to `conflict`, per target, the time the car needs to reach that
point at its current speed, car_gap / max(speed, ARRIVAL_MIN_SPEED) / TTC_MAX, clipped to
+-1 (negative once past; 33 features): the gap a waiting ego has to judge, a ratio a ReLU MLP
only approximates. The `task_lanes` vector is the `paper` one with go straight's roles taken in
the task's lanes (the start lane's leader, the other lane's leader and follower) instead of
the lanes nearest the ego: a lane change past the line keeps the car it cuts in front of in
view (`scenarios.go_straight`); on the left turn it is `paper`. Missing targets are all zeros,
flag included.
"""

from __future__ import annotations

import jax.numpy as jnp

from hybridhrl.scenarios.base import NUM_TARGETS, uses_conflict_gaps
from hybridhrl.sim.layout import wrap_angle

V_SCALE = 15.0  # [m/s]
A_SCALE = 5.0  # [m/s^2]
LAT_SCALE = 20.0  # [m]
LON_SCALE = 50.0  # [m]
DIST_SCALE = 50.0  # [m]
TTC_MAX = 10.0  # [s] time-to-collision cap (no closing motion gives TTC_MAX)

EGO_FEATURES = 6
TARGET_FEATURES = 6
CONFLICT_TARGET_FEATURES = 2
CONFLICT_CLIP = 2.0  # in units of DIST_SCALE
ARRIVAL_MIN_SPEED = 0.5  # [m/s] floor of the speed that divides car_gap (stopped cars)


def observation_size(mode: str) -> int:
    """Length of the observation vector for `mode` ('paper', 'conflict', 'conflict_time' or
    'task_lanes')."""
    base = EGO_FEATURES + NUM_TARGETS * TARGET_FEATURES
    if mode == "conflict":
        return base + NUM_TARGETS * CONFLICT_TARGET_FEATURES
    if mode == "conflict_time":
        return base + NUM_TARGETS * (CONFLICT_TARGET_FEATURES + 1)
    return base


def time_to_collision(ex, ey, evx, evy, ox, oy, ovx, ovy, radius):
    """Constant-velocity time until two cars come within `radius` of each other [s].

    Solves |dp + dv t| = radius for the first t >= 0 (dp, dv: relative position and
    velocity). 0 when already closer than `radius`; TTC_MAX when they never get that close
    (so cars passing in adjacent lanes are not counted as a threat). Shapes broadcast.
    """
    dx, dy = ox - ex, oy - ey
    dvx, dvy = ovx - evx, ovy - evy
    a = dvx * dvx + dvy * dvy
    b = 2.0 * (dx * dvx + dy * dvy)
    c = dx * dx + dy * dy - radius * radius
    disc = b * b - 4.0 * a * c
    root = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / jnp.maximum(2.0 * a, 1e-9)
    hits = (disc > 0.0) & (root >= 0.0) & (a > 1e-9)
    ttc = jnp.where(c <= 0.0, 0.0, jnp.where(hits, root, TTC_MAX))
    return jnp.minimum(ttc, TTC_MAX)


def arrival_time(car_gap, speed):
    """Time for cars to cover `car_gap` [m] at `speed` [m/s], / TTC_MAX, clipped to [-1, 1]."""
    t = car_gap / jnp.maximum(speed, ARRIVAL_MIN_SPEED) / TTC_MAX
    return jnp.clip(t, -1.0, 1.0)


def build_observation(mode, ego, wait_time, stuck_limit, tgt, present):
    """Assemble the normalized vector from ego and per-target quantities.

    Args:
      tgt: dict of per-target arrays of shape (3,): speed, accel, heading, dist, ttc, and
        for the conflict modes car_gap, ego_gap [m].
      present: bool (3,).
    """
    ego_feats = jnp.stack([
        ego.speed / V_SCALE,
        ego.accel / A_SCALE,
        wrap_angle(ego.heading - jnp.pi / 2) / jnp.pi,
        ego.x / LAT_SCALE,
        ego.y / LON_SCALE,
        wait_time / stuck_limit,
    ])
    p = present.astype(jnp.float32)
    target_feats = jnp.stack([
        p,
        tgt["speed"] / V_SCALE,
        tgt["accel"] / A_SCALE,
        wrap_angle(tgt["heading"] - ego.heading) / jnp.pi,
        tgt["dist"] / DIST_SCALE,
        tgt["ttc"] / TTC_MAX,
    ], axis=-1) * p[:, None]
    parts = [ego_feats, target_feats.reshape(-1)]
    if uses_conflict_gaps(mode):
        gaps = jnp.stack([tgt["car_gap"], tgt["ego_gap"]], axis=-1) / DIST_SCALE
        parts.append((jnp.clip(gaps, -CONFLICT_CLIP, CONFLICT_CLIP) * p[:, None]).reshape(-1))
    if mode == "conflict_time":
        parts.append(arrival_time(tgt["car_gap"], tgt["speed"]) * p)
    return jnp.concatenate(parts).astype(jnp.float32)
