"""Oriented-box overlap (SAT): hand-made cases, symmetry, and a polygon reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hybridhrl.sim.collision import box_corners, box_off_road, boxes_overlap

L, W = 4.0, 2.0

overlap = jax.jit(boxes_overlap)


def ov(a, b):
    return bool(overlap(*map(jnp.float32, a), *map(jnp.float32, b)))


# ---------------------------------------------------------------- reference (numpy, float64)
def corners_np(x, y, h, length, width):
    c, s = np.cos(h), np.sin(h)
    lx = np.array([1, -1, -1, 1]) * length / 2
    ly = np.array([1, 1, -1, -1]) * width / 2
    return np.stack([x + c * lx - s * ly, y + s * lx + c * ly], axis=1)


def _clip(poly, p, q):
    """Part of polygon `poly` left of the directed line p -> q (Sutherland-Hodgman step)."""
    def side(v):
        return (q[0] - p[0]) * (v[1] - p[1]) - (q[1] - p[1]) * (v[0] - p[0])

    out = []
    for i in range(len(poly)):
        cur, nxt = poly[i], poly[(i + 1) % len(poly)]
        sc, sn = side(cur), side(nxt)
        if sc >= 0:
            out.append(cur)
        if sc * sn < 0:
            out.append(cur + (nxt - cur) * (sc / (sc - sn)))
    return out


def intersection_area(a, b):
    """Area of the intersection of two counter-clockwise convex quadrilaterals."""
    poly = list(a)
    for j in range(4):
        if not poly:
            return 0.0
        poly = _clip(poly, b[j], b[(j + 1) % 4])
    if len(poly) < 3:
        return 0.0
    x, y = np.array(poly).T
    return 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def reference(a, b, grow):
    (x1, y1, h1, l1, w1), (x2, y2, h2, l2, w2) = a, b
    area = intersection_area(corners_np(x1, y1, h1, l1 + grow, w1 + grow),
                             corners_np(x2, y2, h2, l2 + grow, w2 + grow))
    return area > 1e-12


# ---------------------------------------------------------------- hand-made cases
@pytest.mark.parametrize("gap, expected", [(-0.01, True), (0.0, False), (0.01, False)])
def test_axis_aligned_along_length(gap, expected):
    assert ov((0, 0, 0, L, W), (L + gap, 0, 0, L, W)) is expected


@pytest.mark.parametrize("gap, expected", [(-0.01, True), (0.0, False), (0.01, False)])
def test_axis_aligned_side_by_side(gap, expected):
    assert ov((0, 0, 0, L, W), (0.5, W + gap, 0, L, W)) is expected


def test_perpendicular_boxes():
    # B turned 90 deg: its half extent along x is W/2.
    assert ov((0, 0, 0, L, W), (L / 2 + W / 2 - 0.01, 0, np.pi / 2, L, W))
    assert not ov((0, 0, 0, L, W), (L / 2 + W / 2 + 0.01, 0, np.pi / 2, L, W))
    # Corner-to-corner diagonal offset that only separates along y.
    assert not ov((0, 0, 0, L, W), (1.0, W / 2 + L / 2 + 0.01, np.pi / 2, L, W))


def test_rotated_square_corner_against_face():
    # A 2 x 2 square at 45 deg reaches sqrt(2) along x; A's face is at x = L / 2.
    reach = L / 2 + np.sqrt(2.0)
    assert ov((0, 0, 0, L, W), (reach - 0.01, 0.0, np.pi / 4, 2.0, 2.0))
    assert not ov((0, 0, 0, L, W), (reach + 0.01, 0.0, np.pi / 4, 2.0, 2.0))


def test_separated_only_along_a_rotated_axis():
    # Two 45-degree boxes side by side along their own normal: the world-axis projections
    # overlap, only the boxes' own axes separate them.
    h = np.pi / 4
    n = np.array([-np.sin(h), np.cos(h)])
    for off, expected in [(W - 0.01, True), (W + 0.01, False)]:
        x, y = off * n
        assert ov((0, 0, h, L, W), (x, y, h, L, W)) is expected


def test_identical_and_contained_boxes_overlap():
    assert ov((3, 4, 1.0, L, W), (3, 4, 1.0, L, W))
    assert ov((3, 4, 1.0, L, W), (3.1, 4, 1.3, 1.0, 0.5))


def test_broadcasting_shape():
    x2 = jnp.linspace(-10, 10, 12)
    out = boxes_overlap(0.0, 0.0, 0.0, L, W, x2, x2 * 0, x2 * 0, L, W)
    assert out.shape == (12,)
    out2 = boxes_overlap(x2[:, None], 0.0, 0.0, L, W, x2[None, :], 0.0, 0.0, L, W)
    assert out2.shape == (12, 12)
    assert np.all(np.asarray(out2) == np.asarray(out2).T)


# ---------------------------------------------------------------- property-based
coord = st.floats(-6.0, 6.0, allow_nan=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False)
size = st.floats(0.5, 5.0, allow_nan=False)
box = st.tuples(coord, coord, angle, size, size)


@given(box, box)
def test_overlap_symmetric(a, b):
    assert ov(a, b) == ov(b, a)


@given(box, box)
def test_matches_polygon_reference(a, b):
    # Decide only unambiguous cases: boxes shrunk by 1 mm intersect, or grown by 1 mm don't.
    if reference(a, b, -1e-3):
        assert ov(a, b)
    elif not reference(a, b, 1e-3):
        assert not ov(a, b)


@given(box, box, coord, coord, angle)
def test_invariant_under_rigid_motion(a, b, tx, ty, rot):
    def move(q):
        x, y, h, length, width = q
        c, s = np.cos(rot), np.sin(rot)
        return (c * x - s * y + tx, s * x + c * y + ty, h + rot, length, width)

    if reference(a, b, -1e-3) or not reference(a, b, 1e-3):
        assert ov(a, b) == ov(move(a), move(b))


# ---------------------------------------------------------------- corners and off-road
def test_box_corners_counter_clockwise_with_the_right_area():
    c = np.asarray(box_corners(jnp.float32(1.0), jnp.float32(2.0), jnp.float32(0.7), L, W))
    assert c.shape == (4, 2)
    x, y = c[:, 0], c[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    np.testing.assert_allclose(area, L * W, rtol=1e-5)  # positive: counter-clockwise
    np.testing.assert_allclose(c.mean(0), [1.0, 2.0], atol=1e-5)
    np.testing.assert_allclose(c, corners_np(1.0, 2.0, 0.7, L, W), atol=1e-5)


def test_box_off_road(layout):
    f = jnp.float32
    # In the south arm's incoming inner lane, heading north: on the road.
    assert not bool(box_off_road(layout, f(1.75), f(-30.0), f(np.pi / 2), 4.5, 1.8))
    # In the middle of the box, any heading: on the road.
    assert not bool(box_off_road(layout, f(0.0), f(0.0), f(0.6), 4.5, 1.8))
    # Poking over the road edge at x = 2w = 7 m.
    assert bool(box_off_road(layout, f(6.5), f(-30.0), f(np.pi / 2), 4.5, 1.8))
    # In the corner between two arms.
    assert bool(box_off_road(layout, f(12.0), f(-12.0), f(0.0), 4.5, 1.8))
    # Past the arm end.
    assert bool(box_off_road(layout, f(1.75), f(-79.0), f(np.pi / 2), 4.5, 1.8))
