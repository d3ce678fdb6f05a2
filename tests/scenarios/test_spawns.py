"""Spawned background cars: never overlapping, and starting no faster than the road allows."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hybridhrl import IntersectionEnv, default_params
from hybridhrl.env.env import layout_of
from hybridhrl.env.params import LANE_MARGIN
from hybridhrl.scenarios import SCENARIO_NAMES
from hybridhrl.sim.collision import boxes_overlap
from hybridhrl.sim.vehicles import vehicle_poses

KEYS = jax.random.split(jax.random.PRNGKey(11), 64)


def overlaps(env):
    """Jitted (params) -> (background pairs overlapping, ego on a car) per key of KEYS."""

    def one(key, params):
        _, state = env.reset(key, params)
        layout = layout_of(params)
        ego, veh = state.ego, state.vehicles
        x, y, h = vehicle_poses(layout, veh)
        pair = boxes_overlap(x[:, None], y[:, None], h[:, None], veh.length[:, None],
                             veh.width[:, None], x[None], y[None], h[None], veh.length[None],
                             veh.width[None])
        both = veh.valid[:, None] & veh.valid[None, :] & ~jnp.eye(veh.s.shape[0], dtype=bool)
        ego_hit = boxes_overlap(ego.x, ego.y, ego.heading, params.ego.length, params.ego.width,
                                x, y, h, veh.length, veh.width) & veh.valid
        return jnp.any(pair & both), jnp.any(ego_hit)

    return jax.jit(jax.vmap(one, in_axes=(0, None)))


_CHECKS = {name: overlaps(IntersectionEnv(name)) for name in SCENARIO_NAMES}


@st.composite
def world(draw):
    """Any combination that EnvParams accepts, over the scene and driver ranges."""
    length = draw(st.floats(2.5, 20.0))
    width = draw(st.floats(1.0, 3.0))
    s0_spread = draw(st.floats(0.0, 1.9))
    smallest = length + 2.0 - s0_spread
    turning = 0.5 * width + np.sqrt(0.25 * width**2 + 0.125 * length**2)
    lane_min = max(max(width, 1.8) + LANE_MARGIN, turning) + 0.01
    return {
        "vehicle_length": length,
        "vehicle_width": width,
        "lane_width": draw(st.floats(lane_min, 10.0)),
        "min_spacing": draw(st.floats(smallest + 0.01, smallest + 40.0)),
        "density": draw(st.floats(0.0, 200.0)),
        "arm_length": draw(st.floats(60.0, 200.0)),
        "drivers.min_gap_spread": s0_spread,
        "turn_left_prob": draw(st.floats(0.0, 1.0)),
        "turn_right_prob": draw(st.floats(0.0, 1.0)),
    }


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
@given(over=world())
def test_no_reset_has_overlapping_background_cars(scenario, over):
    params = default_params(scenario, **over)
    pair, ego = map(np.asarray, _CHECKS[scenario](KEYS, params))
    assert not pair.any(), (scenario, over, np.flatnonzero(pair)[:5])
    assert not ego.any(), (scenario, over, np.flatnonzero(ego)[:5])


def test_cars_spawned_at_a_red_light_stop_before_it_without_hard_braking():
    """North-south red from t = 0 (an offset into the east-west green): the oncoming cars of
    the left turn start slow enough to stop at the line, and none brakes hard or runs it."""
    env = IntersectionEnv("left_turn")
    params = default_params("left_turn", ns_green=10.0, offset=16.0)  # NS red for 29 s
    layout = layout_of(params)
    s_line = float(layout.arm_length - layout.stop_line)
    far = jnp.array([500.0, 500.0])

    def episode(key):
        k0, k1 = jax.random.split(key)
        _, state = env.reset(k0, params)
        before = state.vehicles.s + 0.5 * state.vehicles.length < s_line

        def body(state, k):
            state = away(state)
            _, state, *_ = env.step(k, state, jnp.zeros(2), params)
            veh = state.vehicles
            return state, (veh.accel, veh.s + 0.5 * veh.length, veh.valid)

        def away(state):
            ego = state.ego
            ego = type(ego)(**{**ego.__dict__, "x": far[0], "y": far[1], "speed": 0.0 * ego.x})
            hist = jnp.zeros_like(state.ego_history).at[:, 0].set(500.0).at[:, 1].set(500.0)
            return type(state)(**{**state.__dict__, "ego": ego, "ego_history": hist})

        _, (acc, front, valid) = jax.lax.scan(body, away(state), jax.random.split(k1, 250))
        return acc, front, valid, before

    acc, front, valid, before = map(np.asarray, jax.jit(jax.vmap(episode))(
        jax.random.split(jax.random.PRNGKey(5), 128)))
    assert acc.min() > -4.0, acc.min()
    waiting = before[:, None, :] & valid
    assert np.all(front[waiting] <= s_line + 1e-3)
    assert np.any(waiting & (front > s_line - 10.0))  # cars do queue at the line
