"""Initial scenes: collision-free and on the road for 10,000 keys; scenario-specific facts."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl import IntersectionEnv
from hybridhrl.env.env import layout_of
from hybridhrl.scenarios import SCENARIO_NAMES, get_scenario
from hybridhrl.scenarios.base import NO_LANE
from hybridhrl.scenarios.go_straight import ego_lane, lane_centre_x
from hybridhrl.scenarios.left_turn import EGO_ROUTE, conflict_distance
from hybridhrl.sim.collision import box_off_road, boxes_overlap
from hybridhrl.sim.layout import (
    LEFT_TURN,
    NORTH,
    ROUTES_PER_ARM,
    SOUTH,
    STRAIGHT_OUTER,
    pose_on_route,
    route_id,
)
from hybridhrl.sim.vehicles import vehicle_poses

NUM_KEYS = 10_000


def scene_checks(env, params, keys):
    """Per-key flags: ego hits a car, cars overlap each other, anything off road or NaN."""
    layout = layout_of(params)
    ep = params.ego

    def one(key):
        obs, state = env.reset(key, params)
        ego, veh = state.ego, state.vehicles
        vx, vy, vh = vehicle_poses(layout, veh)
        ego_hit = boxes_overlap(ego.x, ego.y, ego.heading, ep.length, ep.width,
                                vx, vy, vh, veh.length, veh.width) & veh.valid
        pair = boxes_overlap(vx[:, None], vy[:, None], vh[:, None], veh.length[:, None],
                             veh.width[:, None], vx[None], vy[None], vh[None],
                             veh.length[None], veh.width[None])
        both = veh.valid[:, None] & veh.valid[None, :] & ~jnp.eye(veh.s.shape[0], dtype=bool)
        veh_off = box_off_road(layout, vx, vy, vh, veh.length, veh.width) & veh.valid
        ego_off = box_off_road(layout, ego.x, ego.y, ego.heading, ep.length, ep.width)
        finite = jnp.all(jnp.isfinite(obs)) & jnp.all(jnp.isfinite(vx) | ~veh.valid)
        return {
            "ego_hit": jnp.any(ego_hit),
            "pair_hit": jnp.any(pair & both),
            "veh_off": jnp.any(veh_off),
            "ego_off": ego_off,
            "not_finite": ~finite,
            "num_valid": jnp.sum(veh.valid),
        }

    return jax.jit(jax.vmap(one))(keys)


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_every_reset_is_collision_free_and_on_road(scenario):
    env = IntersectionEnv(scenario)
    params = env.default_params
    out = scene_checks(env, params, jax.random.split(jax.random.PRNGKey(7), NUM_KEYS))
    for flag in ("ego_hit", "pair_hit", "veh_off", "ego_off", "not_finite"):
        bad = np.flatnonzero(np.asarray(out[flag]))
        assert bad.size == 0, f"{scenario}: {flag} for {bad.size} keys, e.g. index {bad[:5]}"
    # The scenes are not trivially empty.
    assert float(np.mean(out["num_valid"])) > 3.0


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_dense_traffic_resets_are_still_collision_free(scenario):
    env = IntersectionEnv(scenario, max_vehicles=24)
    params = env.default_params
    from hybridhrl import replace_params

    params = replace_params(params, density=120.0, min_spacing=7.0)
    out = scene_checks(env, params, jax.random.split(jax.random.PRNGKey(3), 2000))
    for flag in ("ego_hit", "pair_hit", "veh_off", "ego_off", "not_finite"):
        assert not np.any(np.asarray(out[flag])), (scenario, flag)


def resets(scenario, n, seed=0, **config):
    env = IntersectionEnv(scenario, **config)
    params = env.default_params
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    return env, params, state


def test_left_turn_ego_in_the_south_inner_lane_with_a_clear_road_ahead():
    env, params, state = resets("left_turn", 2000)
    layout = layout_of(params)
    ego, veh = state.ego, state.vehicles
    np.testing.assert_allclose(ego.x, 0.5 * params.lane_width)
    np.testing.assert_allclose(ego.heading, np.pi / 2, atol=1e-6)
    front_to_line = -ego.y - 0.5 * params.ego.length - layout.stop_line
    sc = params.scene
    assert np.all(front_to_line >= sc.ego_distance_min - 1e-4)
    assert np.all(front_to_line <= sc.ego_distance_max + 1e-4)
    assert np.all((ego.speed >= sc.ego_speed_min) & (ego.speed <= sc.ego_speed_max))
    # Background: only oncoming (north-arm) cars, none northbound ahead of the ego.
    arm = np.asarray(veh.route) // ROUTES_PER_ARM
    assert np.all(arm[np.asarray(veh.valid)] == NORTH)
    np.testing.assert_array_equal(state.task.blocked_lane, NO_LANE)


def test_left_turn_targets_are_the_nearest_approaching_straight_cars():
    env, params, state = resets("left_turn", 256)
    layout = layout_of(params)
    scenario = get_scenario("left_turn")

    def one(s):
        idx, present = scenario.targets(layout, s.ego, s.vehicles, s.task)
        dist, crosses = conflict_distance(layout, s.vehicles)
        return idx, present, dist, crosses

    idx, present, dist, crosses = jax.vmap(one)(state)
    idx, present, dist, crosses = map(np.asarray, (idx, present, dist, crosses))
    for b in range(idx.shape[0]):
        d = dist[b][idx[b]][present[b]]
        assert np.all(np.diff(d) >= 0.0)  # nearest first
        assert np.all(crosses[b][idx[b]][present[b]])
        # Nothing approaching that is nearer than the last chosen target was skipped.
        approaching = crosses[b] & (dist[b] > -(0.5 * 4.5 + 3.0))
        n_present = int(present[b].sum())
        assert n_present == min(3, int(approaching.sum()))
        if n_present:
            others = np.setdiff1d(np.flatnonzero(approaching), idx[b][present[b]])
            assert np.all(dist[b][others] >= d.max())


def test_go_straight_blocked_lane_frequencies_and_blocker_at_the_stop_line():
    env, params, state = resets("go_straight", 6000, seed=1)
    layout = layout_of(params)
    blocked = np.asarray(state.task.blocked_lane)
    freq = [np.mean(blocked == v) for v in (0, 1, NO_LANE)]
    np.testing.assert_allclose(freq, [1 / 3, 1 / 3, 1 / 3], atol=0.03)
    veh = state.vehicles
    has = blocked != NO_LANE
    np.testing.assert_array_equal(np.asarray(veh.valid[:, 0]), has)
    np.testing.assert_array_equal(np.asarray(veh.held[:, 0]), has)
    # The blocker's front bumper is at the stop line, in the blocked lane.
    vx, vy, _ = vehicle_poses(layout, veh)
    front = np.asarray(vy[:, 0]) + 0.5 * params.scene.vehicle_length
    np.testing.assert_allclose(front[has], -float(layout.stop_line), atol=1e-3)
    lane_x = np.asarray(lane_centre_x(layout, np.maximum(blocked, 0)))
    np.testing.assert_allclose(np.asarray(vx[:, 0])[has], lane_x[has], atol=1e-4)
    route0 = np.asarray(veh.route[:, 0])
    assert np.all(route0[blocked == 0] == route_id(SOUTH, LEFT_TURN))
    assert np.all(route0[blocked == 1] == route_id(SOUTH, STRAIGHT_OUTER))
    # The ego starts in either lane, centred, heading north.
    lane = np.asarray(state.task.start_lane)
    np.testing.assert_allclose(np.mean(lane), 0.5, atol=0.03)
    np.testing.assert_array_equal(np.asarray(jax.vmap(lambda e: ego_lane(layout, e))(state.ego)),
                                  lane)


def test_go_straight_keeps_the_ego_surroundings_clear():
    env, params, state = resets("go_straight", 2000, seed=2)
    layout = layout_of(params)
    veh, ego = state.vehicles, state.ego
    vx, vy, _ = vehicle_poses(layout, veh)
    same_lane = np.abs(np.asarray(vx) - np.asarray(ego.x)[:, None]) < 0.5
    flowing = np.asarray(veh.valid & ~veh.held) & same_lane
    dy = np.asarray(vy) - np.asarray(ego.y)[:, None]
    sc = params.scene
    assert not np.any(flowing & (dy > -sc.ego_clear_behind) & (dy < sc.ego_clear_ahead))


def test_zero_density_gives_empty_roads_and_padded_targets():
    from hybridhrl import replace_params

    env = IntersectionEnv("left_turn")
    params = replace_params(env.default_params, density=0.0)
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(
        jax.random.split(jax.random.PRNGKey(0), 64), params)
    assert not np.any(np.asarray(state.vehicles.valid))
    np.testing.assert_array_equal(np.asarray(obs[:, 6:]), 0.0)


def test_left_turn_conflict_gaps_match_the_turn_geometry():
    """ego_gap: the entry straight plus R * acos((H - (k + 1/2) w) / R) on the arc for lane k,
    R pi / 4 for an opposing left-turner (the arcs pass closest mid-way; checked by brute
    force), R = H + w/2, minus the ego's distance travelled; car_gap is the conflict distance.
    The `conflict` targets include the opposing left-turners, the paper's never do."""
    env, params, state = resets("left_turn", 256)
    layout = layout_of(params)
    scenario = get_scenario("left_turn")
    w, h = float(layout.lane_width), float(layout.box_half)
    radius = h + 0.5 * w
    entry = float(layout.arm_length) - h

    def one(s):
        idx, present = scenario.targets(layout, s.ego, s.vehicles, s.task, "conflict")
        paper_idx, paper_present = scenario.targets(layout, s.ego, s.vehicles, s.task)
        car_gap, ego_gap = scenario.conflict_gaps(layout, s.ego, s.vehicles, idx)
        dist, _ = conflict_distance(layout, s.vehicles, turners=True)
        return idx, present, car_gap, ego_gap, dist[idx], paper_idx, paper_present

    idx, present, car_gap, ego_gap, dist, paper_idx, paper_present = map(
        np.asarray, jax.vmap(one)(state))
    np.testing.assert_array_equal(car_gap, dist)
    kind = np.asarray(state.vehicles.route) % ROUTES_PER_ARM
    target_kind = np.take_along_axis(kind, idx, axis=1)
    lane = (target_kind == STRAIGHT_OUTER).astype(int)
    arc = np.where(target_kind == LEFT_TURN, 0.25 * np.pi,
                   np.arccos((h - (lane + 0.5) * w) / radius))
    s_ego = np.asarray(state.ego.y) + float(layout.arm_length)  # heading north on the entry
    expected = entry + radius * arc - s_ego[:, None]
    np.testing.assert_allclose(ego_gap[present], expected[present], atol=1e-3)
    for k in (0, 1, LEFT_TURN):
        assert np.any(present & (target_kind == k)), k
    assert not np.any(paper_present & (np.take_along_axis(kind, paper_idx, 1) == LEFT_TURN))
    # Brute force: the two left-turn arcs pass closest at the middle of both.
    s = np.linspace(0.0, 2.0 * entry + 0.5 * np.pi * radius, 2001)
    ego_xy = np.stack(pose_on_route(layout.routes, jnp.full(s.shape, EGO_ROUTE), s)[:2], -1)
    opp = route_id(NORTH, LEFT_TURN)
    opp_xy = np.stack(pose_on_route(layout.routes, jnp.full(s.shape, opp), s)[:2], -1)
    gap = np.linalg.norm(ego_xy[:, None] - opp_xy[None], axis=-1)
    i, j = np.unravel_index(np.argmin(gap), gap.shape)
    np.testing.assert_allclose([s[i], s[j]], entry + 0.25 * np.pi * radius, atol=0.1)


def test_go_straight_conflict_gaps_are_road_and_lane_offsets():
    env, params, state = resets("go_straight", 64)
    layout = layout_of(params)
    scenario = get_scenario("go_straight")

    def one(s):
        idx, present = scenario.targets(layout, s.ego, s.vehicles, s.task)
        return (idx, present, *scenario.conflict_gaps(layout, s.ego, s.vehicles, idx),
                *vehicle_poses(layout, s.vehicles)[:2])

    idx, present, car_gap, ego_gap, vx, vy = map(np.asarray, jax.vmap(one)(state))
    ego_x, ego_y = np.asarray(state.ego.x)[:, None], np.asarray(state.ego.y)[:, None]
    ty = np.take_along_axis(vy, idx, axis=1)
    np.testing.assert_allclose(car_gap[present], (ty - ego_y)[present], atol=1e-4)
    own = np.asarray(jax.vmap(lambda e: ego_lane(layout, e))(state.ego))
    own_x = np.asarray(lane_centre_x(layout, own))[:, None]
    adj_x = np.asarray(lane_centre_x(layout, 1 - own))[:, None]
    # Role order: ego-lane leader, adjacent leader, adjacent follower.
    lane_x = np.concatenate([own_x, adj_x, adj_x], axis=1)
    np.testing.assert_allclose(ego_gap[present], np.abs(ego_x - lane_x)[present], atol=1e-4)
    assert np.all(car_gap[:, 0][present[:, 0]] >= 0.0) and np.all(car_gap[:, 2][present[:, 2]] < 0)


def test_go_straight_task_lanes_roles_keep_the_target_lane_past_the_line():
    """With `task_lanes` the roles are taken in the start lane and the other one wherever the
    ego is; with the paper's nearest-lane reading they swap once the ego is past the line, and
    the follower in the lane it moves into drops out (it is behind the ego in its own lane)."""
    env, params, state = resets("go_straight", 64)
    layout = layout_of(params)
    scenario = get_scenario("go_straight")
    start = np.asarray(state.task.start_lane)
    # Move every ego 0.3 m past the line between the lanes, towards the other lane.
    line = 0.5 * (float(lane_centre_x(layout, 0)) + float(lane_centre_x(layout, 1)))
    sign = np.where(start == 0, 1.0, -1.0)  # lane 1 is the outer one (larger x)
    moved = eqx.tree_at(lambda e: e.x, state.ego, jnp.asarray(line + 0.3 * sign, jnp.float32))

    def roles(ego, s, mode):
        return scenario.targets(layout, ego, s.vehicles, s.task, mode)

    def lanes_of(idx, present):
        vx = np.asarray(jax.vmap(lambda s: vehicle_poses(layout, s.vehicles)[0])(state))
        x = np.take_along_axis(vx, np.asarray(idx), axis=1)
        lane = np.where(np.abs(x - float(lane_centre_x(layout, 0)))
                        <= np.abs(x - float(lane_centre_x(layout, 1))), 0, 1)
        return np.where(np.asarray(present), lane, -1)

    task_idx, task_present = jax.vmap(lambda e, s: roles(e, s, "task_lanes"))(moved, state)
    near_idx, near_present = jax.vmap(lambda e, s: roles(e, s, "paper"))(moved, state)
    task_lanes, near_lanes = lanes_of(task_idx, task_present), lanes_of(near_idx, near_present)
    other = 1 - start
    # task_lanes: role 0 in the start lane, roles 1-2 in the other lane (where present).
    assert np.all(task_lanes[:, 0][task_present[:, 0]] == start[task_present[:, 0]])
    for r in (1, 2):
        assert np.all(task_lanes[:, r][task_present[:, r]] == other[task_present[:, r]])
    # Nearest lane: past the line the "adjacent" lane is the start lane.
    for r in (1, 2):
        assert np.all(near_lanes[:, r][near_present[:, r]] == start[near_present[:, r]])
    assert task_present[:, 2].sum() > 10  # the target-lane followers the test is about
    # Before the line (at the reset) both readings give the same cars.
    t0 = jax.vmap(lambda e, s: roles(e, s, "task_lanes"))(state.ego, state)
    p0 = jax.vmap(lambda e, s: roles(e, s, "paper"))(state.ego, state)
    for a, b in zip(t0, p0, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # On the left turn task_lanes is the paper's observation.
    env_p, params_p, state_p = resets("left_turn", 16)
    env_t = IntersectionEnv("left_turn", observation="task_lanes")
    obs_p = jax.vmap(lambda s: env_p.observe(layout_of(params_p), s, params_p)[0])(state_p)
    obs_t = jax.vmap(lambda s: env_t.observe(layout_of(params_p), s, params_p)[0])(state_p)
    np.testing.assert_array_equal(np.asarray(obs_p), np.asarray(obs_t))
