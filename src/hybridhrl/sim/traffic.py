"""Stepping background vehicles: leader search, IDM, signals, leaving and re-entering.

All functions act on one scene (vehicle arrays of shape (N,)); batch with `jax.vmap`.
Pairwise work is an (N, N) array computation, never a Python loop over vehicles.

Each car follows IDM with its own driver's constants (`hybridhrl.sim.drivers`), the ego with
the ACC model (IDM with the constant-acceleration heuristic). It sees other
cars and the stop lines without delay, and the ego one reaction time late (`perceived_ego`);
braking for the ego is capped at the driver's `brake_cap`, so a cut-in closer than the
reaction-plus-braking distance ends in a collision.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl._checks import check_range
from hybridhrl.sim import idm
from hybridhrl.sim.drivers import (
    DriverParams,
    EgoPose,
    check_spreads,
    desired_speed_bounds,
    draw_drivers,
    driver_idm,
    perceived_ego,
    perceived_ego_accel,
)
from hybridhrl.sim.fusion import computed_once
from hybridhrl.sim.layout import ROUTES_PER_ARM, Layout, jax_tree_take, project_to_route
from hybridhrl.sim.signal import GREEN, RED, YELLOW
from hybridhrl.sim.vehicles import Vehicles

LATERAL_MARGIN = 0.3  # [m] extra lateral clearance when deciding that the ego blocks a route
CROSSING_SIN = 0.5  # |sin| of the heading difference above which the ego crosses a route
#                    (over 30 deg; a lane change stays well below)
MIN_CROSSING_SPEED = 0.5  # [m/s] lateral speed below which a crossing ego is not leaving
REENTRY_DRIVERS = 0x0D21  # `random_words` salt of re-entering drivers (the key's own draws,
# entry gap and desired speed, stay untouched)


class TrafficParams(eqx.Module):
    """Numeric knobs of the background-traffic model."""

    # Centres of the drivers' IDM a, b, T, s0 (their spreads are in `drivers`); max_decel is
    # the physical limit of car following and stop lines, delta the shared exponent.
    idm: idm.IDMParams = idm.IDMParams(max_accel=1.25, comfort_decel=1.75, time_headway=1.4)
    drivers: DriverParams = DriverParams()
    turn_lateral_accel: float = 2.5  # lateral acceleration that limits speed in turns [m/s^2]
    # Cars slow down for a turn along a braking curve from this far before it [m]; 100
    # covers the whole arm, so no car meets the curve already above it.
    turn_slowdown_distance: float = 100.0
    # The curve brakes at this share of the driver's comfortable deceleration: IDM follows a
    # falling desired speed with a lag (its free term brakes only once v exceeds v0), so a
    # curve at the full b makes it brake harder than b near the turn.
    turn_decel_share: float = 0.5
    leave_after: float = 30.0  # a car leaves the scene this far into its exit lane [m]
    entry_gap_min: float = 10.0  # re-entry spacing, lower bound [m]
    entry_gap_mean: float = 25.0  # re-entry spacing, mean (min + exponential) [m]
    # Spawns (initial chains, re-entries) keep each driver's stopping distance to the car
    # ahead and to a red stop line and respect the turn speed (`spawn_speed_limit`,
    # `idm.safe_speed`). False: the world before human drivers (issue 14): chains capped at
    # v <= (gap - s0) / T, re-entry at most at the speed of the car ahead.
    safe_spawn: bool = True
    # A car whose path the ego is crossing (and will leave) brakes as a driver yielding to a
    # crossing car does: the constant deceleration that brings it to the ego's path
    # `clearance_time` after the ego left it, or that stops it `min_gap` short of the ego
    # when it cannot get there that late (`yield_deceleration`). False: IDM follows the
    # crossing ego as a car standing (or, oncoming, driving) in the lane and brakes at its
    # cap for an ego that leaves the lane in a second (the v1 world).
    crossing_yield: bool = True
    # A car following the ego (the ego cut in ahead of it, or drives ahead of it in its lane)
    # drives the ACC model: IDM blended with the constant-acceleration heuristic
    # (`idm.acc_blend`, Kesting, Treiber & Helbing 2010), with the ego's speed and
    # acceleration as perceived one reaction time late. IDM alone brakes for a cut-in at a safe
    # distance far harder than the kinematics need (a median 5.2 m/s^2 where matching the
    # ego's speed 2 m behind it needs 1.5 m/s^2: docs/experiments.md, "Followers of a
    # cutting-in ego"). Cars following each other keep plain IDM (they never cut in).
    # False: IDM for every leader (the world before this change).
    ego_follow_acc: bool = True
    acc_coolness: float = 0.99  # the ACC model's coolness factor c [-], their value

    def __check_init__(self):
        o = "TrafficParams"
        check_range(o, "turn_lateral_accel", self.turn_lateral_accel, 0.0, low_open=True)
        check_range(o, "turn_slowdown_distance", self.turn_slowdown_distance, 0.0)
        check_range(o, "turn_decel_share", self.turn_decel_share, 0.0, 1.0, low_open=True)
        check_range(o, "leave_after", self.leave_after, 0.0)
        check_range(o, "entry_gap_min", self.entry_gap_min, 0.0)
        check_range(o, "entry_gap_mean", self.entry_gap_mean, 0.0)
        check_range(o, "acc_coolness", self.acc_coolness, 0.0, 1.0)
        check_spreads(self.idm, self.drivers)
        cap, spread = self.drivers.brake_cap, self.drivers.brake_cap_spread
        if not any(isinstance(v, jax.core.Tracer) for v in (cap, spread, self.idm.max_decel)):
            # numpy: concrete values, and no XLA program compiled when the module is imported
            check_range("DriverParams", "brake_cap + brake_cap_spread",
                        np.asarray(cap) + np.asarray(spread), 0.0, self.idm.max_decel)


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
    # Pairwise (j, i): j candidate leader (rows), i follower (columns), reduced over the rows:
    # under vmap the pairs are (batch, j, i) and the reduction runs over a middle axis, which
    # XLA:CPU vectorizes across the followers (a reduction over the minor axis of 12 is a
    # slow horizontal one). Along the shared entry the arc lengths compare directly, in a
    # shared exit lane the exit coordinates.
    lead, foll = (lambda a: a[:, None]), (lambda a: a[None, :])
    same_route = foll(veh.route) == lead(veh.route)
    same_entry = (foll(r.entry_lane) == lead(r.entry_lane)) & lead(e <= veh.length)
    same_exit = (foll(r.exit_lane) == lead(r.exit_lane)) & lead(e >= -veh.length)
    along = same_route | same_entry
    ahead = jnp.where(along, lead(veh.s) > foll(veh.s), lead(e) > foll(e))  # never i itself
    gap = jnp.where(along, lead(veh.s - half) - foll(veh.s + half),
                    lead(e - half) - foll(e + half))
    candidate = (along | same_exit) & ahead & lead(veh.valid)
    gap = jnp.where(candidate, gap, idm.FREE_GAP)
    best = jnp.min(gap, axis=0)
    # The nearest leader's speed, without an argmin (a slow pair reduction on CPU).
    lead_speed = jnp.min(jnp.where(gap == foll(best), lead(veh.speed), jnp.inf), axis=0)
    lead_speed = jnp.where(best < idm.FREE_GAP, lead_speed, veh.speed)
    return best, lead_speed


def ego_as_leader(layout: Layout, veh: Vehicles, ego: EgoPose, ego_length, ego_width,
                  yield_depth, clearance_time):
    """Gap and along-route speed of the ego for each vehicle whose path ahead it intrudes into.

    Args:
      ego: the ego pose as each vehicle perceives it, fields broadcastable to (N,).
      yield_depth: (N,) how far the ego's box must reach past the car's side into its path
        before the car treats it as a leader [m]; -LATERAL_MARGIN reacts with that margin
        before any overlap, a late yielder's depth is `DriverParams.late_yield_depth`.
      clearance_time: an ego crossing the path (heading across or against it, moving
        sideways) that will have left it this long before the car reaches the exit point at
        its current speed is no leader [s].

    Returns (gap, ego_speed_along, leaves_in, exit_gap) of shape (N,): gap = FREE_GAP where the
    ego does not block; leaves_in [s] is when a crossing ego will have left the path (inf for
    an ego that is not crossing) and exit_gap [m] the gap to where it leaves it.
    """
    s_e, lat_e, h_route = project_to_route(layout.routes, veh.route, ego.x, ego.y)
    s_e, lat_e = computed_once(s_e, veh.length), computed_once(lat_e, veh.length)
    dh = computed_once(ego.heading - h_route, veh.length)
    c, s = jnp.abs(jnp.cos(dh)), jnp.abs(jnp.sin(dh))
    ego_half_across = 0.5 * ego_length * s + 0.5 * ego_width * c
    ego_half_along = 0.5 * ego_length * c + 0.5 * ego_width * s
    reach = ego_half_across + 0.5 * veh.width - yield_depth  # blocks while |lat| < reach
    blocks = jnp.abs(lat_e) < reach
    ahead = s_e > veh.s
    gap = s_e - veh.s - ego_half_along - 0.5 * veh.length
    # A crossing ego leaves the path at its lateral speed: through the side it moves towards.
    # It crosses when it heads across the path (over 30 deg) or against it (a left-turner
    # entering the oncoming lane), moving sideways at MIN_CROSSING_SPEED or more; it leaves
    # the path `exit_gap` ahead of the car (where it is then, at its along-route speed).
    v_lat = ego.speed * jnp.sin(dh)  # [m/s], + towards the route's left
    v_along = ego.speed * jnp.cos(dh)  # [m/s], + the car's way
    to_leave = jnp.where(v_lat > 0.0, reach - lat_e, reach + lat_e)
    leaves_in = to_leave / jnp.maximum(jnp.abs(v_lat), MIN_CROSSING_SPEED)
    crossing = (jnp.abs(v_lat) >= MIN_CROSSING_SPEED) & ((s > CROSSING_SIN) | (v_along < 0.0))
    exit_gap = gap + v_along * leaves_in
    arrives_in = jnp.maximum(exit_gap, 0.0) / jnp.maximum(veh.speed, 1e-3)
    clears = crossing & (leaves_in + clearance_time < arrives_in)
    gap = jnp.where(blocks & ahead & ~clears, gap, idm.FREE_GAP)
    return (computed_once(gap, veh.length), computed_once(v_along, veh.length),
            computed_once(jnp.where(crossing, leaves_in, jnp.inf), veh.length),
            computed_once(exit_gap, veh.length))


def yield_deceleration(gap, speed, leaves_in, clearance_time, min_gap):
    """Constant deceleration [m/s^2] (negative: room to accelerate) with which a car at `speed`
    reaches the point `min_gap` short of where a crossing ego leaves its path (`gap` metres
    ahead) no sooner than `clearance_time` after the ego has left (in `leaves_in` s), or stops
    there when it would have to stop to arrive that late. All arrays broadcast together.

    With d = gap - min_gap and T = leaves_in + clearance_time: a = 2 (v T - d) / T^2 while
    the car is still moving at T (v >= a T), else a = v^2 / (2 d), the stopping deceleration.
    The two agree where v = a T, so the law is continuous; a car that cannot stop in d gets
    a very large value (it brakes at its cap).
    """
    d = jnp.maximum(gap - min_gap, 0.05)
    t = jnp.maximum(leaves_in + clearance_time, 1e-3)
    a_arrive = 2.0 * (speed * t - d) / t**2
    a_stop = speed**2 / (2.0 * d)
    return jnp.where(speed >= a_arrive * t, a_arrive, a_stop)


def stop_line_gap(layout: Layout, veh: Vehicles, signals, comfort_decel):
    """Gap to the own stop line when the signal says stop, else FREE_GAP; shape (N,).

    Red: stop if the front bumper has not crossed the line. Yellow: stop only if the car can
    do so at `comfort_decel` (scalar or per vehicle).
    """
    arm = veh.route // ROUTES_PER_ARM
    light = signals[arm]
    s_line = layout.arm_length - layout.stop_line
    gap = s_line - (veh.s + 0.5 * veh.length)
    can_stop = gap > veh.speed**2 / (2.0 * comfort_decel)
    must_stop = (light == RED) | ((light == YELLOW) & can_stop)
    before = gap > -0.5
    return jnp.where(must_stop & before & (light != GREEN), jnp.maximum(gap, 0.0), idm.FREE_GAP)


def turn_speed_cap(layout: Layout, route, s, desired_speed, comfort_decel, p: TrafficParams):
    """Desired speed capped near and inside turns [m/s], for cars on `route` at `s`.

    Inside a turn the cap is v_turn = sqrt(turn_lateral_accel * radius). Within
    `turn_slowdown_distance` before it, the cap is the speed from which a car reaches v_turn
    at `turn_decel_share` of its comfortable deceleration b, sqrt(v_turn^2 + 2 share b d).
    A cap that jumps straight to
    v_turn (or to the curve, when the distance is short) makes IDM brake at its limit, and the
    car behind runs into it.
    """
    r = jax_tree_take(layout.routes, route)
    to_turn = r.len_entry - s  # distance to the start of the turn [m]
    near = (to_turn < p.turn_slowdown_distance) & (s < r.len_entry + r.len_mid)
    v_turn = jnp.sqrt(p.turn_lateral_accel * r.radius)
    decel = p.turn_decel_share * comfort_decel
    v_cap = jnp.sqrt(v_turn**2 + 2.0 * decel * jnp.maximum(to_turn, 0.0))
    capped = jnp.minimum(desired_speed, v_cap)
    return jnp.where((r.turn != 0) & near, capped, desired_speed)


def turn_speed_limit(layout: Layout, veh: Vehicles, p: TrafficParams):
    """Each car's desired speed capped for turns (`turn_speed_cap`), shape (N,)."""
    return turn_speed_cap(layout, veh.route, veh.s, veh.desired_speed,
                          veh.driver.comfort_decel, p)


def spawn_speed_limit(layout: Layout, veh: Vehicles, signals, p: TrafficParams):
    """Highest speed at which each car may appear where it is [m/s], shape (N,): its desired
    speed capped for turns, and low enough to stop at a red stop line keeping its stopping
    distance (`idm.safe_speed` with a standing leader). Cars ahead are not considered."""
    d = veh.driver
    gap_s = stop_line_gap(layout, veh, signals, d.comfort_decel)
    v_line = idm.safe_speed(gap_s, 0.0, d.min_gap, d.time_headway, d.comfort_decel)
    return jnp.minimum(turn_speed_limit(layout, veh, p), v_line)


def step_traffic(
    layout: Layout,
    veh: Vehicles,
    ego_seen,
    ego_length,
    ego_width,
    signals,
    p: TrafficParams,
    dt,
) -> Vehicles:
    """Advance every valid background vehicle by one IDM step of `dt` [s].

    Args:
      ego_seen: the ego's recent poses, (H, 4) rows of (x, y, heading, speed), row 0 = the
        ego at the start of this step, row k = k steps earlier
        (`hybridhrl.sim.drivers.push_pose`). Each car reads the pose of one reaction time ago
        (`perceived_ego`).

    The leader is the nearest of: another vehicle (`leader_gaps`), the perceived ego when it
    intrudes into the route ahead (`ego_as_leader`), and a stop line on red; a car following
    the ego drives the ACC model (`TrafficParams.ego_follow_acc`). Braking for the
    ego is capped at the driver's `brake_cap`; the result's `ego_leader` flags the cars that
    reacted to the ego and `accel` holds what they applied. Held vehicles stay put. Vehicles
    that went `leave_after` metres into their exit lane become invalid.
    """
    drv = veh.driver
    ego = perceived_ego(ego_seen, drv.reaction_time, dt)
    depth = jnp.where(drv.late_yield, p.drivers.late_yield_depth, -LATERAL_MARGIN)
    gap_v, speed_v = leader_gaps(layout, veh)
    gap_e, speed_e, leaves_e, exit_e = ego_as_leader(layout, veh, ego, ego_length, ego_width,
                                                     depth, p.drivers.clearance_time)
    # A crossing ego that will leave is yielded to (`yield_deceleration`), not followed.
    yields = p.crossing_yield & (gap_e < idm.FREE_GAP) & (leaves_e < jnp.inf)
    gap_f = jnp.where(yields, idm.FREE_GAP, gap_e)
    gap_s = stop_line_gap(layout, veh, signals, drv.comfort_decel)
    gap = computed_once(jnp.minimum(jnp.minimum(gap_v, gap_f), gap_s), veh.length)
    lead_speed = jnp.where(gap == gap_v, speed_v, jnp.where(gap == gap_f, speed_e, 0.0))
    follows_ego = (gap != gap_v) & (gap == gap_f) & (gap_f < idm.FREE_GAP)
    v0 = turn_speed_limit(layout, veh, p)
    idm_p = driver_idm(drv, p.idm)
    acc = idm.idm_acceleration(veh.speed, v0, gap, veh.speed - lead_speed, idm_p)
    a_ego = jnp.minimum(perceived_ego_accel(ego_seen, drv.reaction_time, dt), idm_p.max_accel)
    a_acc = idm.acc_blend(acc, idm.cah_acceleration(gap, veh.speed, lead_speed, a_ego),
                          idm_p.comfort_decel, p.acc_coolness)
    acc = jnp.where(p.ego_follow_acc & follows_ego, a_acc, acc)
    a_yield = -yield_deceleration(exit_e, veh.speed, leaves_e, p.drivers.clearance_time,
                                  drv.min_gap)
    yield_binds = yields & (a_yield < acc)
    acc = jnp.where(yield_binds, a_yield, acc)
    ego_lead = follows_ego | yield_binds
    acc = jnp.where(ego_lead, jnp.maximum(acc, -drv.brake_cap), acc)
    acc = jnp.where(veh.held, 0.0, acc)
    s_next, v_next, acc = idm.integrate_longitudinal(veh.s, veh.speed, acc, dt)
    moving = veh.valid & ~veh.held
    gone = exit_coordinate(layout, veh) > p.leave_after
    return eqx.tree_at(
        lambda v: (v.s, v.speed, v.accel, v.valid, v.ego_leader),
        veh,
        (
            jnp.where(moving, s_next, veh.s),
            jnp.where(moving, v_next, jnp.where(veh.held, 0.0, veh.speed)),
            jnp.where(moving, acc, 0.0),
            veh.valid & ~(gone & ~veh.held),
            moving & ego_lead,
        ),
    )


def ego_induced_decel(veh: Vehicles):
    """Hardest braking of a car that reacted to the ego in the last step [m/s^2], >= 0, shape
    (...); 0 when no car reacted to the ego or none braked."""
    braking = jnp.where(veh.ego_leader, -veh.accel, 0.0)
    return jnp.maximum(jnp.max(braking, axis=-1), 0.0)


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


def reenter(key, layout: Layout, veh: Vehicles, signals, p: TrafficParams,
            ego: EgoPose | None = None, ego_length=4.5, ego_width=1.8) -> Vehicles:
    """Let recycled empty slots re-enter at their route start when the lane entrance is clear.

    A waiting slot enters (with its rear bumper at the arm end, s = length / 2, at most one per
    lane per step, the lowest index first) when the last car in its entry lane is at least
    `entry_gap` ahead of its front bumper. It brings a new driver (desired speed and
    `draw_drivers`) and draws a new entry gap for its next trip. With `safe_spawn` it enters
    at the highest speed that keeps its stopping distance (`idm.safe_speed`) to that car or,
    when nearer, to a stop line the signal closes, capped for a turn (as `spawn_speed_limit`
    does for a scene); without, at the smaller of its desired speed and that car's speed.
    With `safe_spawn` and an `ego` (its pose now), the ego counts as the last car of a lane
    whose route ahead it occupies: no car enters at full speed a few metres behind a slow
    ego.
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
    s_enter = 0.5 * veh.length
    if ego is not None:
        at_entry = eqx.tree_at(lambda v: v.s, veh, jnp.broadcast_to(s_enter, veh.s.shape))
        gap_e, along_e, _, _ = ego_as_leader(layout, at_entry, ego, ego_length, ego_width,
                                             jnp.full(n, -LATERAL_MARGIN), jnp.inf)
        rear_ego = s_enter + 0.5 * veh.length + gap_e
        use = p.safe_spawn & (gap_e < idm.FREE_GAP) & (rear_ego < clearance)
        clearance = jnp.where(use, rear_ego, clearance)
        last_speed = jnp.where(use, jnp.maximum(along_e, 0.0), last_speed)
    waiting = veh.recycle & ~veh.valid
    lower = jnp.tril(jnp.ones((n, n), bool), k=-1)
    blocked_by_lower = jnp.any(same_lane & lower & waiting[None, :], axis=1)
    enters = waiting & ~blocked_by_lower & (clearance - veh.length >= veh.entry_gap)
    u_speed, u_gap = two_uniforms(key, n)
    v_lo, v_hi = desired_speed_bounds(p.drivers)
    new_v0 = v_lo + u_speed * (v_hi - v_lo)
    new_gap = p.entry_gap_min - jnp.log(u_gap) * (p.entry_gap_mean - p.entry_gap_min)
    new_driver = draw_drivers(key, REENTRY_DRIVERS, p.drivers, p.idm, n)
    ahead_speed = jnp.where(clearance < idm.FREE_GAP, last_speed, new_v0)
    # The nearer of the last car and a stop line the signal closes, as a leader of the new
    # car (its front bumper at s = length), and its speed.
    d = new_driver
    to_line = layout.arm_length - layout.stop_line - veh.length
    light = signals[veh.route // ROUTES_PER_ARM]
    stops = ((light == RED) | ((light == YELLOW) & (to_line > new_v0**2 / (2.0 * d.comfort_decel)))
             ) & (to_line > -0.5)
    gap_car = clearance - veh.length
    line_nearer = stops & (to_line < gap_car)
    room = idm.safe_speed(jnp.where(line_nearer, to_line, gap_car),
                          jnp.where(line_nearer, 0.0, ahead_speed), d.min_gap, d.time_headway,
                          d.comfort_decel)
    v_turn = turn_speed_cap(layout, veh.route, s_enter, new_v0, d.comfort_decel, p)
    speed = jnp.where(p.safe_spawn, jnp.minimum(v_turn, room), jnp.minimum(new_v0, ahead_speed))
    driver = jax.tree_util.tree_map(lambda a, b: jnp.where(enters, a, b), new_driver, veh.driver)
    return eqx.tree_at(
        lambda v: (v.s, v.speed, v.accel, v.desired_speed, v.valid, v.entry_gap, v.driver,
                   v.ego_leader),
        veh,
        (
            jnp.where(enters, s_enter, veh.s),
            jnp.where(enters, speed, veh.speed),
            jnp.where(enters, 0.0, veh.accel),
            jnp.where(enters, new_v0, veh.desired_speed),
            veh.valid | enters,
            jnp.where(enters, new_gap, veh.entry_gap),
            driver,
            veh.ego_leader & ~enters,
        ),
    )


HIDDEN_DRIVERS = 0x4C4B  # `random_words` salt of drivers redrawn by `redraw_hidden`


def redraw_hidden(key, veh: Vehicles, p: TrafficParams) -> Vehicles:
    """`veh` with each car's hidden driver redrawn from the world's priors: what an observer
    who sees every car's position, speed and acceleration, but not who drives it, may assume.

    The driver (IDM headway, minimum gap, acceleration, comfortable deceleration, reaction
    time, braking cap, late yielding) is a fresh `draw_drivers` draw. The desired speed is
    read from what is seen where the IDM tells it: a moving car (v >= 1 m/s) that is not
    braking (a >= -0.1 m/s^2) drives as if on a free road, a = a_max (1 - (v / v0)^delta), so
    v0 = v (1 - a / a_max)^(-1 / delta) with its drawn a_max (a car cruising at constant speed
    shows its desired speed); a car held back by a leader wants at least that, so this is the
    lowest desired speed consistent with what is seen. A braking or standing car shows
    little: a car is not faster than it wants to be, so its desired speed is uniform on
    [max(lo, v), max(hi, v)]. Every desired speed is kept in [max(lo, v), max(hi, v)].
    Positions, speeds, routes and slots are untouched. One scene; vmap for more.
    """
    k_driver, k_speed = jax.random.split(key)
    n = veh.s.shape[-1]
    drivers = draw_drivers(k_driver, HIDDEN_DRIVERS, p.drivers, p.idm, n)
    lo, hi = desired_speed_bounds(p.drivers)
    lo_v, hi_v = jnp.maximum(lo, veh.speed), jnp.maximum(hi, veh.speed)
    prior = lo_v + jax.random.uniform(k_speed, (n,)) * (hi_v - lo_v)
    free_share = jnp.clip(1.0 - jnp.maximum(veh.accel, 0.0) / drivers.max_accel, 1e-3, 1.0)
    seen = veh.speed * free_share ** (-1.0 / p.idm.delta)
    readable = (veh.speed >= 1.0) & (veh.accel >= -0.1)
    v0 = jnp.clip(jnp.where(readable, seen, prior), lo_v, hi_v)
    return dataclasses.replace(veh, driver=drivers, desired_speed=v0)
