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


def boxes_overlap(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    """True where two oriented boxes overlap (strictly; touching boxes do not collide).

    All arguments broadcast together; the result has their broadcast shape. Separating-axis
    test on the four face normals of the two rectangles, in closed form: on box 1's axes box 1
    reaches its half length / width and box 2 reaches l2/2 |cos d| + w2/2 |sin d| (d = h2 - h1),
    and vice versa, so only the two headings' sines and cosines are needed.
    """
    dx, dy = x2 - x1, y2 - y1
    c1, s1 = jnp.cos(h1), jnp.sin(h1)
    c2, s2 = jnp.cos(h2), jnp.sin(h2)
    cos_d = jnp.abs(c1 * c2 + s1 * s2)
    sin_d = jnp.abs(c1 * s2 - s1 * c2)
    hl1, hw1, hl2, hw2 = 0.5 * l1, 0.5 * w1, 0.5 * l2, 0.5 * w2
    # (distance of the centres along the axis, sum of the half extents) for each axis.
    axes = (
        (dx * c1 + dy * s1, hl1 + hl2 * cos_d + hw2 * sin_d),
        (-dx * s1 + dy * c1, hw1 + hl2 * sin_d + hw2 * cos_d),
        (dx * c2 + dy * s2, hl2 + hl1 * cos_d + hw1 * sin_d),
        (-dx * s2 + dy * c2, hw2 + hl1 * sin_d + hw1 * cos_d),
    )
    separated = False
    for dist, reach in axes:
        separated = separated | (jnp.abs(dist) >= reach - TOUCH_TOLERANCE)
    return ~separated


def box_off_road(layout: Layout, x, y, heading, length, width):
    """True where any corner of the box lies off the drivable surface."""
    corners = box_corners(x, y, heading, length, width)
    on = on_drivable_surface(layout, corners[..., 0], corners[..., 1])
    return ~jnp.all(on, axis=-1)
