"""Intersection geometry: four arms, lanes, routes in closed form, the drivable surface.

Frame: x east, y north, origin at the intersection centre, heading counter-clockwise from +x
[rad], lengths in metres. Traffic keeps right. Arm ``a`` (0 south, 1 east, 2 north, 3 west) is
the south arm rotated by ``a * 90 deg`` counter-clockwise.

The south arm, in its own frame: incoming (northbound) lanes at ``x = +w/2`` (inner, index 0)
and ``x = +3w/2`` (outer, index 1); outgoing (southbound) lanes at ``x = -w/2`` and ``-3w/2``.
The box (the conflict area) is ``|x|, |y| <= H`` with ``H = 2w``.

Routes from each arm (``route_id = 4 * arm + kind``):
  kind 0 straight from the inner lane, kind 1 straight from the outer lane,
  kind 2 left turn, inner lane -> inner outgoing lane of the arm to the left,
  kind 3 right turn, outer lane -> outer outgoing lane of the arm to the right.

Every route is an entry straight (length ``L1``), a middle piece (a straight of ``2H`` or a
quarter circle of radius ``R``, length ``L2``) and an exit straight (``L3``). We evaluate
positions and projections in closed form instead of interpolating dense arc-length tables: it is
exact, costs a few flops, and needs no gathers, which matters on CPU at batch 4096.
``route_table`` still produces the dense (x, y, heading, s) table for plotting and tests.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

NUM_ARMS = 4
ROUTES_PER_ARM = 4
NUM_ROUTES = NUM_ARMS * ROUTES_PER_ARM
STRAIGHT_INNER, STRAIGHT_OUTER, LEFT_TURN, RIGHT_TURN = 0, 1, 2, 3
SOUTH, EAST, NORTH, WEST = 0, 1, 2, 3


def wrap_angle(angle):
    """Wrap angles [rad] to [-pi, pi)."""
    return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi


def route_id(arm: int, kind: int) -> int:
    """Route index of `kind` starting on `arm`."""
    return arm * ROUTES_PER_ARM + kind


class Routes(eqx.Module):
    """Closed-form parameters of all routes, each array of shape (NUM_ROUTES,)."""

    x0: jnp.ndarray  # start point x [m]
    y0: jnp.ndarray  # start point y [m]
    h0: jnp.ndarray  # start heading [rad]
    len_entry: jnp.ndarray  # L1 [m]
    len_mid: jnp.ndarray  # L2 [m]
    len_exit: jnp.ndarray  # L3 [m]
    turn: jnp.ndarray  # +1 left, -1 right, 0 straight
    radius: jnp.ndarray  # turn radius [m] (1 for straight routes, unused)
    entry_lane: jnp.ndarray  # int, global incoming-lane id = 2 * arm + lane index
    exit_lane: jnp.ndarray  # int, global outgoing-lane id = 2 * arm + lane index

    @property
    def length(self):
        return self.len_entry + self.len_mid + self.len_exit


class Layout(eqx.Module):
    """Geometry derived from the lane width and arm length (all scalars but `routes`)."""

    lane_width: jnp.ndarray  # w [m]
    arm_length: jnp.ndarray  # distance from the centre to the end of each arm [m]
    box_half: jnp.ndarray  # H = 2 w [m]
    stop_line: jnp.ndarray  # distance of the stop lines from the centre [m]
    routes: Routes


def _rotate(x, y, angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    return c * x - s * y, s * x + c * y


def make_layout(lane_width, arm_length, stop_line_gap=1.0) -> Layout:
    """Build the intersection for lane width `w` [m] and arm length [m].

    Args:
      lane_width: scalar, lane width [m].
      arm_length: scalar, centre-to-arm-end distance [m]; must exceed the box half size.
      stop_line_gap: distance of the stop line before the box edge [m].
    """
    w = jnp.asarray(lane_width, jnp.float32)
    a_len = jnp.asarray(arm_length, jnp.float32)
    h = 2.0 * w
    straight = a_len - h
    # Canonical south-arm routes (start at y = -A heading north).
    lx = jnp.array([0.5, 1.5, 0.5, 1.5]) * w
    turn = jnp.array([0.0, 0.0, 1.0, -1.0])
    radius = jnp.stack([w * 0 + 1.0, w * 0 + 1.0, 2.5 * w, 0.5 * w])
    mid = jnp.where(turn == 0, 2.0 * h, radius * jnp.pi / 2)
    arms = jnp.repeat(jnp.arange(NUM_ARMS), ROUTES_PER_ARM)
    rot = arms * (jnp.pi / 2)
    x0, y0 = _rotate(jnp.tile(lx, NUM_ARMS), -a_len * jnp.ones(NUM_ROUTES), rot)
    kinds = jnp.tile(jnp.arange(ROUTES_PER_ARM), NUM_ARMS)
    lane_idx = jnp.array([0, 1, 0, 1])
    entry_lane = 2 * arms + jnp.tile(lane_idx, NUM_ARMS)
    # Straight exits on the opposite arm, left on the arm to the left (west of south = arm+3),
    # right on the arm to the right (east of south = arm+1).
    exit_arm = jnp.where(kinds <= 1, (arms + 2) % 4,
                         jnp.where(kinds == 2, (arms + 3) % 4, (arms + 1) % 4))
    exit_lane = 2 * exit_arm + jnp.tile(lane_idx, NUM_ARMS)
    routes = Routes(
        x0=x0,
        y0=y0,
        h0=wrap_angle(jnp.pi / 2 + rot),
        len_entry=jnp.full(NUM_ROUTES, 1.0) * straight,
        len_mid=jnp.tile(mid, NUM_ARMS),
        len_exit=jnp.full(NUM_ROUTES, 1.0) * straight,
        turn=jnp.tile(turn, NUM_ARMS),
        radius=jnp.tile(radius, NUM_ARMS),
        entry_lane=entry_lane.astype(jnp.int32),
        exit_lane=exit_lane.astype(jnp.int32),
    )
    return Layout(
        lane_width=w,
        arm_length=a_len,
        box_half=h,
        stop_line=h + jnp.asarray(stop_line_gap, jnp.float32),
        routes=routes,
    )


def jax_tree_take(routes: Routes, rid):
    """Select route parameters for route ids `rid` (any shape)."""
    return jax.tree_util.tree_map(lambda a: a[rid], routes)


def _unit(h):
    return jnp.cos(h), jnp.sin(h)


def pose_on_route(routes: Routes, rid, s):
    """Position and heading at arc length `s` on route `rid`.

    Args:
      routes: all routes.
      rid: int array, route ids, shape (...).
      s: float array, arc length from the route start [m], shape (...). Values outside
        [0, length] extend the first/last straight.

    Returns:
      (x, y, heading), each shape (...).
    """
    r = jax_tree_take(routes, rid)
    return _pose(r, s)


def _pose(r: Routes, s):
    ux0, uy0 = _unit(r.h0)
    s1 = jnp.minimum(s, r.len_entry)
    x1 = r.x0 + ux0 * r.len_entry
    y1 = r.y0 + uy0 * r.len_entry
    sm = jnp.clip(s - r.len_entry, 0.0, r.len_mid)
    is_turn = r.turn != 0
    safe_r = jnp.where(is_turn, r.radius, 1.0)
    dphi = jnp.where(is_turn, r.turn * sm / safe_r, 0.0)
    hm = r.h0 + dphi
    # Arc: p = p1 + turn * R * (n(h0) - n(h)), n(h) = (-sin h, cos h).
    ax = x1 + r.turn * safe_r * (-jnp.sin(r.h0) + jnp.sin(hm))
    ay = y1 + r.turn * safe_r * (jnp.cos(r.h0) - jnp.cos(hm))
    mx = jnp.where(is_turn, ax, x1 + ux0 * sm)
    my = jnp.where(is_turn, ay, y1 + uy0 * sm)
    se = s - r.len_entry - r.len_mid
    ux2, uy2 = _unit(hm)
    in_entry = s < r.len_entry
    in_exit = se > 0
    x = jnp.where(in_entry, r.x0 + ux0 * s1, jnp.where(in_exit, mx + ux2 * se, mx))
    y = jnp.where(in_entry, r.y0 + uy0 * s1, jnp.where(in_exit, my + uy2 * se, my))
    heading = wrap_angle(jnp.where(in_entry, r.h0, hm))
    return x, y, heading


def project_to_route(routes: Routes, rid, px, py):
    """Closest-point projection of points onto routes.

    Args:
      rid: int array of route ids, shape (...).
      px, py: point coordinates [m], broadcastable to rid's shape.

    Returns:
      (s, lateral, heading): arc length of the closest route point [m] (unclipped along the
      first/last straights), signed lateral offset [m] (positive = left of the route), route
      heading there [rad].
    """
    r = jax_tree_take(routes, rid)
    return _project(r, px, py)


def _project_line(x0, y0, h, px, py):
    ux, uy = _unit(h)
    dx, dy = px - x0, py - y0
    along = dx * ux + dy * uy
    lat = -dx * uy + dy * ux
    return along, lat


def _project(r: Routes, px, py):
    # Entry straight.
    a1, l1 = _project_line(r.x0, r.y0, r.h0, px, py)
    x1, y1, _ = _pose(r, r.len_entry)
    h2 = r.h0 + r.turn * jnp.pi / 2
    x2, y2, _ = _pose(r, r.len_entry + r.len_mid)
    a3, l3 = _project_line(x2, y2, h2, px, py)
    is_turn = r.turn != 0
    safe_r = jnp.where(is_turn, r.radius, 1.0)
    # Arc centre: p1 + turn * R * n(h0).
    cx = x1 + r.turn * safe_r * (-jnp.sin(r.h0))
    cy = y1 + r.turn * safe_r * jnp.cos(r.h0)
    rho = jnp.hypot(px - cx, py - cy)
    ang = jnp.arctan2(py - cy, px - cx)
    ang0 = jnp.arctan2(y1 - cy, x1 - cx)
    progress = wrap_angle(r.turn * (ang - ang0))  # in [-pi, pi)
    progress = jnp.clip(progress, 0.0, jnp.pi / 2)
    a2_turn = progress * safe_r
    l2_turn = r.turn * (safe_r - rho)
    # Middle straight (straight routes): project on the entry line.
    a2 = jnp.where(is_turn, a2_turn, a1 - r.len_entry)
    l2 = jnp.where(is_turn, l2_turn, l1)
    # Distance to each clipped piece.
    ex, ey, _ = _pose(r, r.len_entry + jnp.clip(a2, 0.0, r.len_mid))
    d2 = jnp.hypot(px - ex, py - ey)
    d1 = jnp.where(a1 <= r.len_entry, jnp.abs(l1), jnp.hypot(px - x1, py - y1))
    d3 = jnp.where(a3 >= 0.0, jnp.abs(l3), jnp.hypot(px - x2, py - y2))
    s1 = jnp.minimum(a1, r.len_entry)
    s2 = r.len_entry + jnp.clip(a2, 0.0, r.len_mid)
    s3 = r.len_entry + r.len_mid + jnp.maximum(a3, 0.0)
    best1 = (d1 <= d2) & (d1 <= d3)
    best3 = (~best1) & (d3 < d2)
    s = jnp.where(best1, s1, jnp.where(best3, s3, s2))
    lat = jnp.where(best1, l1, jnp.where(best3, l3, l2))
    _, _, heading = _pose(r, s)
    return s, lat, heading


def route_table(layout: Layout, rid: int, num_points: int = 200):
    """Dense arc-length table of one route: arrays (num_points,) of x, y, heading, s."""
    r = jax_tree_take(layout.routes, rid)
    s = jnp.linspace(0.0, r.len_entry + r.len_mid + r.len_exit, num_points)
    x, y, heading = _pose(r, s)
    return x, y, heading, s


def lane_centre_offset(layout: Layout, lane_index):
    """Offset of incoming lane `lane_index` (0 inner, 1 outer) from the road centre line [m]."""
    return (jnp.asarray(lane_index) + 0.5) * layout.lane_width


def on_drivable_surface(layout: Layout, px, py):
    """True where points lie on the road surface (the two crossing roads, up to the arm ends).

    Args:
      px, py: point coordinates [m], any shape.
    """
    h = layout.box_half
    a = layout.arm_length
    ns_road = (jnp.abs(px) <= h) & (jnp.abs(py) <= a)
    ew_road = (jnp.abs(py) <= h) & (jnp.abs(px) <= a)
    return ns_road | ew_road
