"""Stepping background vehicles: leader search, IDM, signals, leaving and re-entering.

All functions act on one scene (vehicle arrays of shape (N,)); batch with `jax.vmap`.
Pairwise work is an (N, N) array computation, never a Python loop over vehicles.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl._checks import check_range
from hybridhrl.sim import idm
from hybridhrl.sim.bicycle import EgoState
from hybridhrl.sim.layout import ROUTES_PER_ARM, Layout, jax_tree_take, project_to_route
from hybridhrl.sim.signal import GREEN, RED, YELLOW
from hybridhrl.sim.vehicles import Vehicles

LATERAL_MARGIN = 0.3  # [m] extra lateral clearance when deciding that the ego blocks a route


class TrafficParams(eqx.Module):
    """Numeric knobs of the background-traffic model."""

    idm: idm.IDMParams = idm.IDMParams()
    turn_lateral_accel: float = 2.5  # lateral acceleration that limits speed in turns [m/s^2]
    turn_slowdown_distance: float = 15.0  # start slowing this far before a turn [m]
    leave_after: float = 30.0  # a car leaves the scene this far into its exit lane [m]
    entry_speed_min: float = 8.0  # desired speed of re-entering cars, lower bound [m/s]
    entry_speed_max: float = 14.0  # desired speed of re-entering cars, upper bound [m/s]
    entry_gap_min: float = 10.0  # re-entry spacing, lower bound [m]
    entry_gap_mean: float = 25.0  # re-entry spacing, mean (min + exponential) [m]

    def __check_init__(self):
        check_range("TrafficParams", "turn_lateral_accel", self.turn_lateral_accel, 0.0,
                    low_open=True)
        check_range("TrafficParams", "leave_after", self.leave_after, 0.0)
        check_range("TrafficParams", "entry_speed_min", self.entry_speed_min, 0.0, low_open=True)
        check_range("TrafficParams", "entry_speed_max", self.entry_speed_max,
                    self.entry_speed_min if not isinstance(self.entry_speed_min, jax.core.Tracer)
                    else 0.0)
        check_range("TrafficParams", "entry_gap_min", self.entry_gap_min, 0.0)
        check_range("TrafficParams", "entry_gap_mean", self.entry_gap_mean, 0.0)


def exit_coordinate(layout: Layout, veh: Vehicles):
    """Arc length past the start of the exit straight [m] (negative before it), shape (N,)."""
    r = jax_tree_take(layout.routes, veh.route)
    return veh.s - r.len_entry - r.len_mid


def leader_gaps(layout: Layout, veh: Vehicles):
    """Nearest leader among the background vehicles, for each vehicle.

    A vehicle j leads vehicle i when it is ahead on the same route, ahead in the same incoming
    lane until it is a car length into its exit straight (a turner's box still reaches into
    the straight path early in its turn), or ahead in the exit lane that i merges into.

    Returns:
      gap: bumper-to-bumper gap [m], FREE_GAP when there is no leader, shape (N,).
      lead_speed: the leader's speed [m/s] (the own speed when there is none), shape (N,).
    """
    r = jax_tree_take(layout.routes, veh.route)
    e = veh.s - r.len_entry - r.len_mid
    half = 0.5 * veh.length
    # Pairwise (i, j): i follower (rows), j candidate leader (columns). Along the shared
    # entry the arc lengths compare directly, in a shared exit lane the exit coordinates.
    col, row = (lambda a: a[None, :]), (lambda a: a[:, None])
    same_route = row(veh.route) == col(veh.route)
    same_entry = (row(r.entry_lane) == col(r.entry_lane)) & col(e <= veh.length)
    same_exit = (row(r.exit_lane) == col(r.exit_lane)) & col(e >= -veh.length)
    along = same_route | same_entry
    ahead = jnp.where(along, col(veh.s) > row(veh.s), col(e) > row(e))  # never i itself
    gap = jnp.where(along, col(veh.s - half) - row(veh.s + half),
                    col(e - half) - row(e + half))
    candidate = (along | same_exit) & ahead & col(veh.valid)
    gap = jnp.where(candidate, gap, idm.FREE_GAP)
    best = jnp.min(gap, axis=1)
    # The nearest leader's speed, without an argmin (a slow pair reduction on CPU).
    lead_speed = jnp.min(jnp.where(gap == row(best), col(veh.speed), jnp.inf), axis=1)
    lead_speed = jnp.where(best < idm.FREE_GAP, lead_speed, veh.speed)
    return best, lead_speed


def ego_as_leader(layout: Layout, veh: Vehicles, ego: EgoState, ego_length, ego_width):
    """Gap and along-route speed of the ego for each vehicle whose route ahead it overlaps.

    Returns (gap, ego_speed_along) of shape (N,), gap = FREE_GAP where the ego does not block.
    """
    s_e, lat_e, h_route = project_to_route(layout.routes, veh.route, ego.x, ego.y)
    dh = ego.heading - h_route
    c, s = jnp.abs(jnp.cos(dh)), jnp.abs(jnp.sin(dh))
    ego_half_across = 0.5 * ego_length * s + 0.5 * ego_width * c
    ego_half_along = 0.5 * ego_length * c + 0.5 * ego_width * s
    blocks = jnp.abs(lat_e) < ego_half_across + 0.5 * veh.width + LATERAL_MARGIN
    ahead = s_e > veh.s
    gap = s_e - veh.s - ego_half_along - 0.5 * veh.length
    gap = jnp.where(blocks & ahead, gap, idm.FREE_GAP)
    return gap, ego.speed * jnp.cos(dh)


def stop_line_gap(layout: Layout, veh: Vehicles, signals, comfort_decel):
    """Gap to the own stop line when the signal says stop, else FREE_GAP; shape (N,).

    Red: stop if the front bumper has not crossed the line. Yellow: stop only if the car can
    do so at `comfort_decel`.
    """
    arm = veh.route // ROUTES_PER_ARM
    light = signals[arm]
    s_line = layout.arm_length - layout.stop_line
    gap = s_line - (veh.s + 0.5 * veh.length)
    can_stop = gap > veh.speed**2 / (2.0 * comfort_decel)
    must_stop = (light == RED) | ((light == YELLOW) & can_stop)
    before = gap > -0.5
    return jnp.where(must_stop & before & (light != GREEN), jnp.maximum(gap, 0.0), idm.FREE_GAP)


def turn_speed_limit(layout: Layout, veh: Vehicles, p: TrafficParams):
    """Desired speed capped near and inside turns [m/s], shape (N,).

    Inside a turn the cap is v_turn = sqrt(turn_lateral_accel * radius). Within
    `turn_slowdown_distance` before it, the cap is the speed from which a car reaches v_turn
    at the IDM comfortable deceleration, sqrt(v_turn^2 + 2 b d). A cap that jumps straight to
    v_turn makes IDM brake at its limit, and the car behind runs into it.
    """
    r = jax_tree_take(layout.routes, veh.route)
    to_turn = r.len_entry - veh.s  # distance to the start of the turn [m]
    near = (to_turn < p.turn_slowdown_distance) & (veh.s < r.len_entry + r.len_mid)
    v_turn = jnp.sqrt(p.turn_lateral_accel * r.radius)
    v_cap = jnp.sqrt(v_turn**2 + 2.0 * p.idm.comfort_decel * jnp.maximum(to_turn, 0.0))
    capped = jnp.minimum(veh.desired_speed, v_cap)
    return jnp.where((r.turn != 0) & near, capped, veh.desired_speed)


def step_traffic(
    layout: Layout,
    veh: Vehicles,
    ego: EgoState,
    ego_length,
    ego_width,
    signals,
    p: TrafficParams,
    dt,
) -> Vehicles:
    """Advance every valid background vehicle by one IDM step of `dt` [s].

    The leader is the nearest of: another vehicle (`leader_gaps`), the ego when it overlaps the
    route ahead (`ego_as_leader`), and a stop line on red. Held vehicles stay put.
    Vehicles that went `leave_after` metres into their exit lane become invalid.
    """
    gap_v, speed_v = leader_gaps(layout, veh)
    gap_e, speed_e = ego_as_leader(layout, veh, ego, ego_length, ego_width)
    gap_s = stop_line_gap(layout, veh, signals, p.idm.comfort_decel)
    gap = jnp.minimum(jnp.minimum(gap_v, gap_e), gap_s)
    lead_speed = jnp.where(gap == gap_v, speed_v, jnp.where(gap == gap_e, speed_e, 0.0))
    v0 = turn_speed_limit(layout, veh, p)
    acc = idm.idm_acceleration(veh.speed, v0, gap, veh.speed - lead_speed, p.idm)
    acc = jnp.where(veh.held, 0.0, acc)
    s_next, v_next, acc = idm.integrate_longitudinal(veh.s, veh.speed, acc, dt)
    moving = veh.valid & ~veh.held
    gone = exit_coordinate(layout, veh) > p.leave_after
    return eqx.tree_at(
        lambda v: (v.s, v.speed, v.accel, v.valid),
        veh,
        (
            jnp.where(moving, s_next, veh.s),
            jnp.where(moving, v_next, jnp.where(veh.held, 0.0, veh.speed)),
            jnp.where(moving, acc, 0.0),
            veh.valid & ~(gone & ~veh.held),
        ),
    )


def two_uniforms(key, n: int):
    """Two independent uniforms in (0, 1) per slot, shape (n,) each, from one 32-bit draw.

    Each uses 16 bits (resolution 1.5e-5, plenty for a desired speed and an entry gap): the
    threefry hash is a large share of a step on CPU, so draw half as many words.
    """
    bits = jax.random.bits(key, (n,), jnp.uint32)
    scale = 1.0 / 65536.0
    hi = ((bits >> 16).astype(jnp.float32) + 0.5) * scale
    lo = ((bits & 0xFFFF).astype(jnp.float32) + 0.5) * scale
    return hi, lo


def reenter(key, layout: Layout, veh: Vehicles, p: TrafficParams) -> Vehicles:
    """Let recycled empty slots re-enter at their route start when the lane entrance is clear.

    A waiting slot enters (with its rear bumper at the arm end, s = length / 2, at most one per
    lane per step, the lowest index first) when the last car in its entry lane is at least
    `entry_gap` ahead of its front bumper. It enters at the smaller of its new desired speed
    and that car's speed, and draws a new entry gap and desired speed for its next trip.
    """
    r = jax_tree_take(layout.routes, veh.route)
    n = veh.s.shape[-1]
    same_lane = r.entry_lane[:, None] == r.entry_lane[None, :]
    rear = veh.s - 0.5 * veh.length
    occupied = same_lane & veh.valid[None, :]
    rear_in_lane = jnp.where(occupied, rear[None, :], idm.FREE_GAP)
    clearance = jnp.min(rear_in_lane, axis=1)
    # Speed of that last car (min over ties, without an argmin).
    last_speed = jnp.min(jnp.where(rear_in_lane == clearance[:, None], veh.speed[None, :],
                                   jnp.inf), axis=1)
    waiting = veh.recycle & ~veh.valid
    lower = jnp.tril(jnp.ones((n, n), bool), k=-1)
    blocked_by_lower = jnp.any(same_lane & lower & waiting[None, :], axis=1)
    s_enter = 0.5 * veh.length
    enters = waiting & ~blocked_by_lower & (clearance - veh.length >= veh.entry_gap)
    u_speed, u_gap = two_uniforms(key, n)
    new_v0 = p.entry_speed_min + u_speed * (p.entry_speed_max - p.entry_speed_min)
    new_gap = p.entry_gap_min - jnp.log(u_gap) * (p.entry_gap_mean - p.entry_gap_min)
    ahead_speed = jnp.where(clearance < idm.FREE_GAP, last_speed, new_v0)
    return eqx.tree_at(
        lambda v: (v.s, v.speed, v.accel, v.desired_speed, v.valid, v.entry_gap),
        veh,
        (
            jnp.where(enters, s_enter, veh.s),
            jnp.where(enters, jnp.minimum(new_v0, ahead_speed), veh.speed),
            jnp.where(enters, 0.0, veh.accel),
            jnp.where(enters, new_v0, veh.desired_speed),
            veh.valid | enters,
            jnp.where(enters, new_gap, veh.entry_gap),
        ),
    )
