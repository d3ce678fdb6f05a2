"""Intersection geometry: routes continuous, headings consistent, ends in the right lanes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hybridhrl.sim.layout import (
    EAST,
    LEFT_TURN,
    NORTH,
    NUM_ROUTES,
    RIGHT_TURN,
    SOUTH,
    STRAIGHT_INNER,
    STRAIGHT_OUTER,
    WEST,
    make_layout,
    on_drivable_surface,
    pose_on_route,
    project_to_route,
    route_id,
    route_table,
    wrap_angle,
)

W, A = 3.5, 80.0
ALL_ROUTES = list(range(NUM_ROUTES))


def lengths(layout):
    r = layout.routes
    return np.asarray(r.len_entry + r.len_mid + r.len_exit)


def end_pose(layout, rid):
    length = lengths(layout)[rid]
    x, y, h = pose_on_route(layout.routes, jnp.int32(rid), jnp.float32(length))
    return float(x), float(y), float(h)


def assert_heading(h, expected):
    assert abs(float(wrap_angle(jnp.float32(h - expected)))) < 1e-4


@pytest.mark.parametrize("rid", ALL_ROUTES)
def test_routes_are_continuous_with_spacing_ds(layout, rid):
    n = 801
    x, y, h, s = (np.asarray(a, np.float64) for a in route_table(layout, rid, n))
    ds = s[1] - s[0]
    step = np.hypot(np.diff(x), np.diff(y))
    # Chords of the arcs are slightly shorter than ds; never longer, never jumps.
    assert np.all(step <= ds * (1 + 1e-3) + 1e-4)
    assert np.all(step >= ds * (1 - 2e-3) - 1e-4)
    np.testing.assert_allclose(s[-1], lengths(layout)[rid], rtol=1e-6)


@pytest.mark.parametrize("rid", ALL_ROUTES)
def test_headings_follow_the_finite_difference_direction(layout, rid):
    x, y, _, s = (np.asarray(a, np.float64) for a in route_table(layout, rid, 801))
    fd = np.arctan2(np.diff(y), np.diff(x))
    # A chord of an arc points along the tangent at its middle.
    s_mid = jnp.asarray(0.5 * (s[1:] + s[:-1]), jnp.float32)
    _, _, h_mid = pose_on_route(layout.routes, jnp.full(s_mid.shape, rid, jnp.int32), s_mid)
    err = np.angle(np.exp(1j * (fd - np.asarray(h_mid, np.float64))))
    r = layout.routes
    joints = np.asarray([r.len_entry[rid], r.len_entry[rid] + r.len_mid[rid]])
    straddles = np.any((s[:-1, None] < joints) & (s[1:, None] > joints), axis=1)
    assert np.max(np.abs(err[~straddles])) < 2e-3
    # Across the joints too, the heading turns by no more than ds / radius per sample.
    _, _, h, _ = route_table(layout, rid, 801)
    dh = np.abs(np.angle(np.exp(1j * np.diff(np.asarray(h, np.float64)))))
    assert np.max(dh) <= (s[1] - s[0]) / float(r.radius[rid]) + 1e-4


@pytest.mark.parametrize("rid", ALL_ROUTES)
def test_route_table_matches_pose_on_route(layout, rid):
    x, y, h, s = route_table(layout, rid, 101)
    px, py, ph = pose_on_route(layout.routes, jnp.full(s.shape, rid, jnp.int32), s)
    np.testing.assert_allclose(px, x, atol=1e-4)  # float32 at 80 m
    np.testing.assert_allclose(py, y, atol=1e-4)
    np.testing.assert_allclose(wrap_angle(ph - h), 0.0, atol=1e-5)


@pytest.mark.parametrize("rid", ALL_ROUTES)
def test_routes_lie_on_the_drivable_surface(layout, rid):
    x, y, _, _ = route_table(layout, rid, 401)
    # The last point sits exactly on the arm end (off by float32 rounding).
    assert bool(jnp.all(on_drivable_surface(layout, x[:-1], y[:-1])))


def test_route_lengths_closed_form(layout):
    h = 2 * W
    straight = A - h
    r = lengths(layout)
    for arm in range(4):
        np.testing.assert_allclose(r[route_id(arm, STRAIGHT_INNER)], 2 * A, rtol=1e-6)
        np.testing.assert_allclose(r[route_id(arm, STRAIGHT_OUTER)], 2 * A, rtol=1e-6)
        np.testing.assert_allclose(r[route_id(arm, LEFT_TURN)],
                                   2 * straight + 2.5 * W * np.pi / 2, rtol=1e-6)
        np.testing.assert_allclose(r[route_id(arm, RIGHT_TURN)],
                                   2 * straight + 0.5 * W * np.pi / 2, rtol=1e-6)


def test_south_arm_routes_start_in_their_lanes_heading_north(layout):
    for kind, x in [(STRAIGHT_INNER, W / 2), (STRAIGHT_OUTER, 1.5 * W), (LEFT_TURN, W / 2),
                    (RIGHT_TURN, 1.5 * W)]:
        px, py, ph = pose_on_route(layout.routes, jnp.int32(route_id(SOUTH, kind)), 0.0)
        np.testing.assert_allclose([px, py], [x, -A], atol=1e-5)
        assert_heading(ph, np.pi / 2)


def test_left_turn_from_south_ends_in_the_westbound_inner_lane(layout):
    x, y, h = end_pose(layout, route_id(SOUTH, LEFT_TURN))
    np.testing.assert_allclose([x, y], [-A, W / 2], atol=1e-4)
    assert_heading(h, np.pi)


def test_right_turn_from_south_ends_in_the_eastbound_outer_lane(layout):
    x, y, h = end_pose(layout, route_id(SOUTH, RIGHT_TURN))
    np.testing.assert_allclose([x, y], [A, -1.5 * W], atol=1e-4)
    assert_heading(h, 0.0)


def test_straight_routes_keep_their_lane(layout):
    x, y, h = end_pose(layout, route_id(SOUTH, STRAIGHT_INNER))
    np.testing.assert_allclose([x, y], [W / 2, A], atol=1e-4)
    x, y, h = end_pose(layout, route_id(NORTH, STRAIGHT_OUTER))
    np.testing.assert_allclose([x, y], [-1.5 * W, -A], atol=1e-4)
    assert_heading(h, -np.pi / 2)


def test_other_arms_are_rotations_of_the_south_arm(layout):
    # East arm starts at x = +A heading west; its left turn ends southbound, inner lane.
    px, py, ph = pose_on_route(layout.routes, jnp.int32(route_id(EAST, STRAIGHT_INNER)), 0.0)
    np.testing.assert_allclose([px, py], [A, W / 2], atol=1e-4)
    assert_heading(ph, np.pi)
    x, y, h = end_pose(layout, route_id(EAST, LEFT_TURN))
    np.testing.assert_allclose([x, y], [-W / 2, -A], atol=1e-4)
    assert_heading(h, -np.pi / 2)
    x, y, h = end_pose(layout, route_id(WEST, RIGHT_TURN))
    np.testing.assert_allclose([x, y], [-1.5 * W, -A], atol=1e-4)
    assert_heading(h, -np.pi / 2)


def test_lane_ids_match_the_geometry(layout):
    r = layout.routes
    for rid in ALL_ROUTES:
        arm, kind = divmod(rid, 4)
        assert int(r.entry_lane[rid]) == 2 * arm + (kind in (STRAIGHT_OUTER, RIGHT_TURN))
    # Routes that end at the same place share the exit lane id, and only those.
    ends = {rid: np.round(end_pose(layout, rid)[:2], 2).tolist() for rid in ALL_ROUTES}
    for a in ALL_ROUTES:
        for b in ALL_ROUTES:
            same_end = ends[a] == ends[b]
            assert same_end == (int(r.exit_lane[a]) == int(r.exit_lane[b])), (a, b)


project = jax.jit(project_to_route)


@given(st.integers(0, NUM_ROUTES - 1), st.floats(0.0, 1.0))
def test_project_inverts_pose_on_route(rid, frac):
    layout = make_layout(W, A, 1.0)
    s = jnp.float32(frac * lengths(layout)[rid])
    x, y, h = pose_on_route(layout.routes, jnp.int32(rid), s)
    s2, lat, h2 = project(layout.routes, jnp.int32(rid), x, y)
    np.testing.assert_allclose(s2, s, atol=2e-3)
    assert abs(float(lat)) < 2e-3
    assert_heading(float(h2), float(h))


@given(st.integers(0, NUM_ROUTES - 1), st.floats(0.0, 1.0), st.floats(-0.8, 0.8))
def test_project_recovers_lateral_offsets(rid, frac, offset):
    # Offsets below the smallest turn radius (1.75 m) have a unique closest route point.
    layout = make_layout(W, A, 1.0)
    s = jnp.float32(frac * lengths(layout)[rid])
    x, y, h = pose_on_route(layout.routes, jnp.int32(rid), s)
    px, py = x - offset * jnp.sin(h), y + offset * jnp.cos(h)  # positive = left
    s2, lat, _ = project(layout.routes, jnp.int32(rid), px, py)
    np.testing.assert_allclose(s2, s, atol=5e-3)
    np.testing.assert_allclose(lat, offset, atol=2e-3)


def test_project_extends_the_end_straights(layout):
    rid = jnp.int32(route_id(SOUTH, STRAIGHT_INNER))
    s, lat, _ = project_to_route(layout.routes, rid, W / 2 + 0.5, -A - 10.0)
    np.testing.assert_allclose([s, lat], [-10.0, -0.5], atol=1e-4)
    rid = jnp.int32(route_id(SOUTH, LEFT_TURN))
    total = lengths(layout)[int(rid)]
    s, lat, _ = project_to_route(layout.routes, rid, -A - 5.0, W / 2)
    np.testing.assert_allclose(s, total + 5.0, atol=1e-3)


def test_on_drivable_surface(layout):
    pts = {
        (0.0, 0.0): True,
        (1.75, -40.0): True,
        (-6.9, 70.0): True,
        (70.0, 6.9): True,
        (7.1, -40.0): False,
        (10.0, 10.0): False,
        (-20.0, -20.0): False,
        (0.0, -80.5): False,
        (81.0, 0.0): False,
    }
    x = jnp.array([p[0] for p in pts])
    y = jnp.array([p[1] for p in pts])
    np.testing.assert_array_equal(on_drivable_surface(layout, x, y), list(pts.values()))


def test_layout_scales_with_lane_width():
    wide = make_layout(4.0, 90.0, 2.0)
    np.testing.assert_allclose(wide.box_half, 8.0)
    np.testing.assert_allclose(wide.stop_line, 10.0)
    x, y, h = end_pose(wide, route_id(SOUTH, LEFT_TURN))
    np.testing.assert_allclose([x, y], [-90.0, 2.0], atol=1e-4)
