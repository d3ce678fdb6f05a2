"""Scalar default reward from the events and step signals (DESIGN.md §4 terms).

The per-layer hybrid reward (credit assignment by the active option) lives in
`hybridhrl.train.hybrid_reward`; this is the single reward a flat agent sees.
"""

from __future__ import annotations

import jax.numpy as jnp


def step_penalties(info, w):
    """Per-step shaping terms (all >= 0), each a scalar: time, jerk_long, jerk_lat, lane, unsafe."""
    return {
        "time": jnp.asarray(w.time_penalty, jnp.float32),
        "jerk_long": w.jerk_penalty * (jnp.abs(info["jerk_long"]) > w.jerk_limit),
        "jerk_lat": w.jerk_penalty * (jnp.abs(info["jerk_lat"]) > w.jerk_limit),
        "lane": w.lane_deviation_penalty * info["lane_deviation"],
        "unsafe": w.unsafe_penalty * (info["min_ttc"] < w.unsafe_ttc),
    }


def default_reward(info, w):
    """Success bonus minus failure penalties minus all shaping terms."""
    shaping = sum(step_penalties(info, w).values())
    terminal = (
        w.success_reward * info["success"]
        - w.collision_penalty * info["collision"]
        - w.off_road_penalty * info["off_road"]
        - w.timeout_penalty * info["timeout"]
    )
    return (terminal - shaping).astype(jnp.float32)
