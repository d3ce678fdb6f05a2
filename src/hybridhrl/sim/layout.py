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
    # Derived in `make_layout` so that poses and projections need no trig of route constants.
    ux0: jnp.ndarray  # cos h0
    uy0: jnp.ndarray  # sin h0
    x1: jnp.ndarray  # end of the entry straight (start of the middle piece) [m]
    y1: jnp.ndarray
    cx: jnp.ndarray  # arc centre [m] (= (x1, y1) on straight routes)
    cy: jnp.ndarray
    x2: jnp.ndarray  # start of the exit straight [m]
    y2: jnp.ndarray
    h2: jnp.ndarray  # exit heading [rad]
    ux2: jnp.ndarray  # cos h2
    uy2: jnp.ndarray  # sin h2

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
    h0 = wrap_angle(jnp.pi / 2 + rot)
    turn_all = jnp.tile(turn, NUM_ARMS)
    radius_all = jnp.tile(radius, NUM_ARMS)
    len_mid = jnp.tile(mid, NUM_ARMS)
    len_entry = jnp.full(NUM_ROUTES, 1.0) * straight
    ux0, uy0 = jnp.cos(h0), jnp.sin(h0)
    x1, y1 = x0 + ux0 * len_entry, y0 + uy0 * len_entry
    # Arc centre: p1 + turn * R * n(h0), n(h) = (-sin h, cos h); the arc ends a quarter turn on.
    cx = x1 - turn_all * radius_all * uy0
    cy = y1 + turn_all * radius_all * ux0
    h2 = wrap_angle(h0 + turn_all * jnp.pi / 2)
    ux2, uy2 = jnp.cos(h2), jnp.sin(h2)
    is_turn = turn_all != 0
    x2 = jnp.where(is_turn, cx - turn_all * radius_all * (-uy2), x1 + ux0 * len_mid)
    y2 = jnp.where(is_turn, cy - turn_all * radius_all * ux2, y1 + uy0 * len_mid)
    routes = Routes(
        x0=x0,
        y0=y0,
        h0=h0,
        len_entry=len_entry,
        len_mid=len_mid,
        len_exit=jnp.full(NUM_ROUTES, 1.0) * straight,
        turn=turn_all,
        radius=radius_all,
        entry_lane=entry_lane.astype(jnp.int32),
        exit_lane=exit_lane.astype(jnp.int32),
        ux0=ux0, uy0=uy0, x1=x1, y1=y1, cx=cx, cy=cy, x2=x2, y2=y2, h2=h2, ux2=ux2, uy2=uy2,
    )
    return Layout(
        lane_width=w,
        arm_length=a_len,
        box_half=h,
        stop_line=h + jnp.asarray(stop_line_gap, jnp.float32),
        routes=routes,
    )


def jax_tree_take(routes: Routes, rid):
    """Select route parameters for route ids `rid` (any shape).

    One row gather per dtype from the fields stacked into a (NUM_ROUTES, F) table, not one
    gather per field: XLA:CPU runs a gather of scalars slowly (21 of them over the 12 vehicle
    slots were about half of a batched env step), a gather of rows is a plain copy. The values
    are the same either way.
    """
    leaves, treedef = jax.tree_util.tree_flatten(routes)
    groups: dict = {}
    for i, leaf in enumerate(leaves):
        groups.setdefault(jnp.result_type(leaf), []).append(i)
    out = [None] * len(leaves)
    for idx in groups.values():
        rows = jnp.stack([leaves[i] for i in idx], axis=-1)[rid]  # rid.shape + (F,)
        for j, i in enumerate(idx):
            out[i] = rows[..., j]
    return jax.tree_util.tree_unflatten(treedef, out)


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
    # Middle piece: the arc turns the radius vector (p1 - c) by dphi; straight routes have
    # turn = 0 and move along the entry direction instead.
    is_turn = r.turn != 0
    sm = jnp.clip(s - r.len_entry, 0.0, r.len_mid)
    dphi = r.turn * sm / r.radius
    c, sn = jnp.cos(dphi), jnp.sin(dphi)
    rx, ry = r.x1 - r.cx, r.y1 - r.cy
    mx = jnp.where(is_turn, r.cx + c * rx - sn * ry, r.x1 + r.ux0 * sm)
    my = jnp.where(is_turn, r.cy + sn * rx + c * ry, r.y1 + r.uy0 * sm)
    se = s - r.len_entry - r.len_mid
    in_entry = s < r.len_entry
    in_exit = se > 0
    x = jnp.where(in_entry, r.x0 + r.ux0 * s, jnp.where(in_exit, r.x2 + r.ux2 * se, mx))
    y = jnp.where(in_entry, r.y0 + r.uy0 * s, jnp.where(in_exit, r.y2 + r.uy2 * se, my))
    heading = jnp.where(in_entry, r.h0, jnp.where(in_exit, r.h2, wrap_angle(r.h0 + dphi)))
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


def _project_line(x0, y0, ux, uy, px, py):
    dx, dy = px - x0, py - y0
    along = dx * ux + dy * uy
    lat = -dx * uy + dy * ux
    return along, lat


def _project(r: Routes, px, py):
    # Entry and exit straights (unclipped lines).
    a1, l1 = _project_line(r.x0, r.y0, r.ux0, r.uy0, px, py)
    a3, l3 = _project_line(r.x2, r.y2, r.ux2, r.uy2, px, py)
    # Middle piece. Arc: angle travelled from the radius vector (p1 - c) to (p - c).
    is_turn = r.turn != 0
    rx, ry = r.x1 - r.cx, r.y1 - r.cy
    vx, vy = px - r.cx, py - r.cy
    rho = jnp.sqrt(vx * vx + vy * vy)
    progress = r.turn * jnp.arctan2(rx * vy - ry * vx, rx * vx + ry * vy)
    on_arc = (progress >= 0.0) & (progress <= jnp.pi / 2)
    a2 = jnp.where(is_turn, progress * r.radius, a1 - r.len_entry)
    a2c = jnp.clip(a2, 0.0, r.len_mid)
    l2 = jnp.where(is_turn, r.turn * (r.radius - rho), l1)
    # Squared distances to the three clipped pieces (an off-arc point is nearest to an end
    # point, which the straights already cover).
    to1 = (px - r.x1) ** 2 + (py - r.y1) ** 2
    to2 = (px - r.x2) ** 2 + (py - r.y2) ** 2
    d1 = jnp.where(a1 <= r.len_entry, l1 * l1, to1)
    d3 = jnp.where(a3 >= 0.0, l3 * l3, to2)
    d2 = jnp.where(is_turn, jnp.where(on_arc, l2 * l2, jnp.minimum(to1, to2)),
                   l1 * l1 + (a2 - a2c) ** 2)
    best1 = (d1 <= d2) & (d1 <= d3)
    best3 = (~best1) & (d3 < d2)
    s = jnp.where(best1, jnp.minimum(a1, r.len_entry),
                  jnp.where(best3, r.len_entry + r.len_mid + jnp.maximum(a3, 0.0),
                            r.len_entry + a2c))
    lat = jnp.where(best1, l1, jnp.where(best3, l3, l2))
    h_mid = wrap_angle(r.h0 + r.turn * a2c / r.radius)
    heading = jnp.where(best1, r.h0, jnp.where(best3, r.h2, h_mid))
    return s, lat, heading


def route_table(layout: Layout, rid: int, num_points: int = 200):
    """Dense arc-length table of one route: arrays (num_points,) of x, y, heading, s."""
    r = jax_tree_take(layout.routes, rid)
    s = jnp.linspace(0.0, r.len_entry + r.len_mid + r.len_exit, num_points)
    x, y, heading = _pose(r, s)
    return x, y, heading, s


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
