"""The trajectory layer's waypoint grid."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.control import options
from hybridhrl.control.waypoints import (
    WaypointGrid,
    default_waypoint,
    margin_argmax,
    nearest_waypoint,
    num_waypoints,
    rule_waypoint,
    waypoint_action,
    waypoint_targets,
)
from hybridhrl.scenarios.base import layout_of
from hybridhrl.sim.collision import box_off_road
from scenes import base, no_cars, with_ego, with_task


def test_grid_size_and_validation():
    grid = WaypointGrid(lateral_offsets=(-1.0, 0.0, 1.0), speed_levels=(0.0, 1.0))
    assert num_waypoints(grid) == 6
    with pytest.raises(ValueError, match="speed_levels"):
        WaypointGrid(speed_levels=(-1.0,))
    with pytest.raises(ValueError, match="lookahead"):
        WaypointGrid(lookahead=0.0)


def test_candidates_offset_the_reference_point_and_snap_back():
    _, params, state = base("go_straight")
    state = with_task(no_cars(with_ego(state, 1.75, -40.0, jnp.pi / 2, 6.0)), 0, -1)
    grid = WaypointGrid(lateral_offsets=(-1.0, 0.0, 1.0), speed_levels=(0.5, 1.0), lookahead=6.0)
    cands = np.asarray(waypoint_targets("go_straight", options.CONSERVATIVE, state, params, grid))
    assert cands.shape == (6, 3)
    # Offset-major order; positive offsets are to the left (west when heading north).
    assert cands[0, 0] == pytest.approx(1.75 + 1.0) and cands[4, 0] == pytest.approx(1.75 - 1.0)
    assert np.allclose(cands[:, 1], -40.0 + 6.0)
    own = rule_waypoint("go_straight", options.CONSERVATIVE, state, params, grid)
    assert np.allclose(cands[3], np.asarray(own), atol=1e-5)  # offset 0, factor 1
    assert cands[2, 2] == pytest.approx(0.5 * cands[3, 2])
    for k in range(6):
        assert int(nearest_waypoint(jnp.asarray(cands), jnp.asarray(cands[k]))) == k



@pytest.mark.parametrize("lane_x", [1.75, 5.25])  # the inner and the outer (curb) lane
def test_on_road_moves_only_the_candidates_off_the_road_back_onto_the_path(lane_x):
    """With `on_road`, no candidate puts the ego's box off the drivable surface; those that
    would (the outer lane's 1 m offset towards the curb, 7 m from the centre line: its box
    reaches 7.15 m) move to the path at their own speed, the rest are unchanged."""
    _, params, state = base("go_straight")
    state = with_task(no_cars(with_ego(state, lane_x, -40.0, jnp.pi / 2, 6.0)), 0, -1)
    grid = WaypointGrid(lateral_offsets=(-1.0, -0.5, 0.0, 0.5, 1.0), speed_levels=(0.5, 1.0))
    cands = [np.asarray(waypoint_targets("go_straight", options.CONSERVATIVE, state, params,
                                         dataclasses.replace(grid, on_road=on)))
             for on in (False, True)]
    ego_p = params.ego

    def off(c):
        return np.asarray(box_off_road(layout_of(params), c[:, 0], c[:, 1], jnp.pi / 2,
                                       ego_p.length, ego_p.width))

    moved = off(cands[0])
    assert not off(cands[1]).any()
    assert np.array_equal(cands[1][~moved], cands[0][~moved])
    path = cands[0][4:6]  # offset 0 at both speeds
    assert np.allclose(cands[1][moved], path[np.flatnonzero(moved) % 2])
    assert moved.sum() == (2 if lane_x > 5 else 0)  # the curb side only; the inner lane's
    # offset towards the centre line is on the road (the oncoming lanes)


def test_waypoint_action_is_bounded_and_vmappable():
    _, params, state = base("left_turn")
    grid = WaypointGrid()

    def act(option):
        wps = waypoint_targets("left_turn", option, state, params, grid)
        return jax.vmap(lambda w: waypoint_action(state, params, w))(wps)

    acts = jax.jit(jax.vmap(act))(jnp.array([0, 1]))
    assert acts.shape == (2, num_waypoints(grid), 2)
    assert bool(jnp.all(jnp.abs(acts) <= 1.0))


@pytest.mark.parametrize("scenario", ["go_straight", "left_turn"])
@pytest.mark.parametrize("speed", [0.0, 3.0, 9.0])
def test_controller_lookahead_makes_the_own_waypoint_the_options_command(scenario, speed):
    """With lookahead_mode 'controller' the grid's (offset 0, factor 1) waypoint, tracked by
    the PID layer, is exactly the option's own controller's command, at any speed."""
    _, params, state = base(scenario)
    if scenario == "go_straight":
        state = with_task(no_cars(with_ego(state, 1.75, -40.0, jnp.pi / 2, speed)), 0, -1)
    else:
        state = eqx.tree_at(lambda s: s.ego.speed, state, jnp.float32(speed))
    grid = WaypointGrid(lookahead_mode="controller")
    own = default_waypoint(grid)
    assert own == 2 * 4 + 2  # offsets (-1, -0.5, 0, 0.5, 1) x factors (0, 0.5, 1, 1.25)
    for option in (options.CONSERVATIVE, options.PROACTIVE):
        cands = waypoint_targets(scenario, option, state, params, grid)
        got = waypoint_action(state, params, cands[own])
        expect = options.option_action(scenario, option, state, params)
        np.testing.assert_allclose(np.asarray(got), np.asarray(expect), atol=1e-6)
        np.testing.assert_allclose(np.asarray(rule_waypoint(scenario, option, state, params,
                                                            grid)), np.asarray(cands[own]),
                                   atol=1e-6)
    fixed = waypoint_targets(scenario, options.CONSERVATIVE, state, params, WaypointGrid())
    assert not np.allclose(np.asarray(fixed), np.asarray(
        waypoint_targets(scenario, options.CONSERVATIVE, state, params, grid)))
    with pytest.raises(ValueError, match="lookahead_mode"):
        WaypointGrid(lookahead_mode="far")


def test_margin_argmax_leaves_the_default_only_for_a_clear_gain():
    q = jnp.array([1.0, 1.2, 1.05, 0.9])
    assert int(margin_argmax(q, 2, 0.0)) == 1  # plain argmax
    assert int(margin_argmax(q, 2, 0.1)) == 1  # 1.2 - 1.05 = 0.15 > 0.1
    assert int(margin_argmax(q, 2, 0.2)) == 2  # not by more than 0.2: the default
    assert int(margin_argmax(q, 1, 5.0)) == 1  # the default is the best anyway
    batch = jax.vmap(lambda row: margin_argmax(row, 0, 0.5))(jnp.array([[0.0, 0.4], [0.0, 0.6]]))
    assert batch.tolist() == [0, 1]


def test_a_margin_needs_the_options_own_waypoint_in_the_grid():
    assert default_waypoint(WaypointGrid(lateral_offsets=(0.0, 1.0), speed_levels=(1.0, 0.5),
                                         margin=0.3)) == 0
    with pytest.raises(ValueError, match="margin"):
        WaypointGrid(lateral_offsets=(-0.5, 0.5), margin=0.3)
    with pytest.raises(ValueError, match="margin"):
        WaypointGrid(speed_levels=(0.5, 1.5), margin=0.3)
    with pytest.raises(ValueError, match="margin"):
        WaypointGrid(margin=-1.0)
    WaypointGrid(lateral_offsets=(-0.5, 0.5), margin=0.0)  # the plain argmax needs none
