"""Oriented-box overlap by the separating-axis theorem, and the off-road test."""

from __future__ import annotations

import jax.numpy as jnp

from hybridhrl.sim.layout import Layout, on_drivable_surface

TOUCH_TOLERANCE = 1e-6  # [m] overlaps smaller than this count as touching, not colliding


def box_corners(x, y, heading, length, width):
    """Corners of oriented boxes, shape (..., 4, 2), counter-clockwise from front-left."""
    c, s = jnp.cos(heading), jnp.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    lx = jnp.stack([hl, -hl, -hl, hl], axis=-1) * jnp.ones_like(x)[..., None]
    ly = jnp.stack([hw, hw, -hw, -hw], axis=-1) * jnp.ones_like(x)[..., None]
    cx = x[..., None] + c[..., None] * lx - s[..., None] * ly
    cy = y[..., None] + s[..., None] * lx + c[..., None] * ly
    return jnp.stack([cx, cy], axis=-1)


def _half_extent_on(axis_c, axis_s, heading, length, width):
    """Half extent of a box of `heading` projected on the unit axis (axis_c, axis_s)."""
    c, s = jnp.cos(heading), jnp.sin(heading)
    along = jnp.abs(c * axis_c + s * axis_s)
    across = jnp.abs(-s * axis_c + c * axis_s)
    return 0.5 * length * along + 0.5 * width * across


def boxes_overlap(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    """True where two oriented boxes overlap (strictly; touching boxes do not collide).

    All arguments broadcast together; the result has their broadcast shape. Uses the four
    face normals of the two rectangles as candidate separating axes, in closed form
    (projected half extents), so no corners are materialized.
    """
    dx, dy = x2 - x1, y2 - y1
    separated = jnp.zeros(jnp.broadcast_shapes(jnp.shape(dx), jnp.shape(h2), jnp.shape(h1)), bool)
    for h in (h1, h1 + jnp.pi / 2, h2, h2 + jnp.pi / 2):
        ac, as_ = jnp.cos(h), jnp.sin(h)
        dist = jnp.abs(dx * ac + dy * as_)
        reach = _half_extent_on(ac, as_, h1, l1, w1) + _half_extent_on(ac, as_, h2, l2, w2)
        separated = separated | (dist >= reach - TOUCH_TOLERANCE)
    return ~separated


def box_off_road(layout: Layout, x, y, heading, length, width):
    """True where any corner of the box lies off the drivable surface."""
    corners = box_corners(x, y, heading, length, width)
    on = on_drivable_surface(layout, corners[..., 0], corners[..., 1])
    return ~jnp.all(on, axis=-1)
