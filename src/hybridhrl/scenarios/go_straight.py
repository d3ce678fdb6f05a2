"""Go straight (the paper's Car 2): cross the intersection, changing lanes past a blockage.

Ego: a random incoming lane of the south arm. With probabilities from `SceneParams`, the left
(inner) lane is blocked by a left-turner standing at the stop line, or the right (outer) lane by
a stopped car, or nothing is blocked. Other northbound cars flow in the free lanes (they re-enter
upstream after leaving), so a lane change needs a gap. Goal: the north exit, any lane.

Target roles, in order: the leader in the ego's lane, the leader in the adjacent lane, the
follower in the adjacent lane. The ego's lane is the one whose centre is nearest (the paper's
reading), or with the `task_lanes` observation the start lane, whichever lane the ego is in:
then the adjacent lane is always the one a lane change goes to, and its follower (the car a
change cuts in front of) stays in view once the ego is past the line. With the nearest lane
that car drops out of the observation there: in the committed go-straight 3-layer run (seed
0), 14 of its 26 forced brakes were braked by a car the agent could not see at that step.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.scenarios.base import (
    ALL_GREEN,
    NO_LANE,
    SceneParams,
    Task,
    chain_start_speeds,
    register,
    scene_drivers,
    spaced_chain,
)
from hybridhrl.sim import idm
from hybridhrl.sim.bicycle import EgoParams, EgoState, make_ego
from hybridhrl.sim.drivers import constant_drivers
from hybridhrl.sim.layout import (
    LEFT_TURN,
    SOUTH,
    STRAIGHT_INNER,
    STRAIGHT_OUTER,
    Layout,
    jax_tree_take,
    pose_on_route,
    route_id,
    wrap_angle,
)
from hybridhrl.sim.traffic import spawn_speed_limit
from hybridhrl.sim.vehicles import Vehicles, vehicle_poses

NORTHBOUND_COS = 0.7  # cos of the largest heading error for a car to count as northbound


def lane_centre_x(layout: Layout, lane):
    """x [m] of northbound lane `lane` (0 inner/left, 1 outer/right)."""
    return (jnp.asarray(lane) + 0.5) * layout.lane_width


def ego_lane(layout: Layout, ego: EgoState):
    """Northbound lane whose centre is nearest to the ego (0 or 1), int32."""
    return jnp.where(jnp.abs(ego.x - lane_centre_x(layout, 0)) <= jnp.abs(
        ego.x - lane_centre_x(layout, 1)), 0, 1).astype(jnp.int32)


def lane_members(layout: Layout, veh: Vehicles, lane):
    """Valid northbound cars whose centre lies in northbound lane `lane`, and their (x, y)."""
    x, y, h = vehicle_poses(layout, veh)
    inside = jnp.abs(x - lane_centre_x(layout, lane)) < 0.5 * layout.lane_width
    north = jnp.cos(h - jnp.pi / 2) > NORTHBOUND_COS
    return veh.valid & inside & north, y


def lane_neighbours(layout: Layout, ego: EgoState, veh: Vehicles, lane):
    """Leader and follower of the ego's position in `lane`.

    Returns (lead_idx, lead_present, follow_idx, follow_present); the indices are int32 scalars.
    """
    member, y = lane_members(layout, veh, lane)
    dy = y - ego.y
    ahead = jnp.where(member & (dy >= 0.0), dy, idm.FREE_GAP)
    behind = jnp.where(member & (dy < 0.0), -dy, idm.FREE_GAP)
    lead, follow = jnp.argmin(ahead), jnp.argmin(behind)
    return lead, ahead[lead] < idm.FREE_GAP, follow, behind[follow] < idm.FREE_GAP


class GoStraight:
    name = "go_straight"

    def init_scene(self, key, layout: Layout, scene: SceneParams, ego_p: EgoParams, traffic,
                   num_vehicles: int, signals=ALL_GREEN):
        k_lane, k_block, k_d, k_v, k_c0, k_c1, k_speed, k_front = jax.random.split(key, 8)
        start_lane = jax.random.randint(k_lane, (), 0, 2).astype(jnp.int32)
        u = jax.random.uniform(k_block, ())
        blocked = jnp.where(
            u < scene.blocked_left_prob, 0,
            jnp.where(u < scene.blocked_left_prob + scene.blocked_right_prob, 1, NO_LANE),
        ).astype(jnp.int32)
        # Behind the blocker in its lane the ego starts clear of it (a long blocker reaches
        # past ego_distance_min; 0.5 m is the clearance kept).
        behind = jnp.where(blocked == start_lane, scene.vehicle_length + 0.5, 0.0)
        dist = jax.random.uniform(k_d, (), minval=jnp.maximum(scene.ego_distance_min, behind),
                                  maxval=scene.ego_distance_max)
        speed = jax.random.uniform(k_v, (), minval=scene.ego_speed_min, maxval=scene.ego_speed_max)
        ego_y = -(layout.stop_line + dist + 0.5 * ego_p.length)
        ego = make_ego(lane_centre_x(layout, start_lane), ego_y, jnp.pi / 2, speed)

        n = num_vehicles
        r_in = jax_tree_take(layout.routes, route_id(SOUTH, STRAIGHT_INNER))
        s_line = layout.arm_length - layout.stop_line
        s_ego = ego_y + layout.arm_length  # south-arm routes start at y = -arm_length

        # Slot 0: the blocker, front bumper at the stop line, standing still.
        blocker_route = jnp.where(blocked == 0, route_id(SOUTH, LEFT_TURN),
                                  route_id(SOUTH, STRAIGHT_OUTER))
        blocker_s = s_line - 0.5 * scene.vehicle_length

        # Slots 1..n-1: flowing northbound traffic, alternating lanes.
        m = n - 1
        lane = jnp.arange(m) % 2
        rank = jnp.arange(m) // 2
        per_lane = (m + 1) // 2
        far_end = r_in.len_entry + r_in.len_mid + traffic.leave_after
        mean = 1000.0 / jnp.maximum(scene.density, 1e-3)
        fronts = far_end - jax.random.uniform(k_front, (2,), maxval=mean)
        s0, g0 = spaced_chain(k_c0, per_lane, fronts[0], scene)
        s1, g1 = spaced_chain(k_c1, per_lane, fronts[1], scene)
        s = jnp.where(lane == 0, s0[rank], s1[rank])
        gap = jnp.where(lane == 0, g0[rank], g1[rank])
        in_blocked = lane == blocked
        behind_blocker = in_blocked & (s < blocker_s + scene.min_spacing)
        in_ego_lane = lane == start_lane
        near_ego = in_ego_lane & (s > s_ego - scene.ego_clear_behind) & (
            s < s_ego + scene.ego_clear_ahead)
        on_map = s >= 0.5 * scene.vehicle_length  # the whole car inside the arm
        flow_valid = on_map & ~behind_blocker & ~near_ego
        v0, flow_driver = scene_drivers(k_speed, traffic, m)
        # The blocker never moves: any driver does.
        driver = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]),
                                        constant_drivers(1, traffic.idm), flow_driver)

        has_blocker = blocked != NO_LANE
        ones = jnp.ones(n)
        veh = Vehicles(
            route=jnp.concatenate([blocker_route[None],
                                   route_id(SOUTH, STRAIGHT_INNER) + lane]).astype(jnp.int32),
            s=jnp.concatenate([blocker_s[None], s]),
            speed=jnp.concatenate([jnp.zeros(1), v0]),
            accel=jnp.zeros(n),
            desired_speed=jnp.concatenate([jnp.ones(1), v0]),
            length=ones * scene.vehicle_length,
            width=ones * scene.vehicle_width,
            valid=jnp.concatenate([has_blocker[None], flow_valid]),
            held=jnp.concatenate([has_blocker[None], jnp.zeros(m, bool)]),
            recycle=jnp.concatenate([jnp.zeros(1, bool), ~in_blocked]),
            entry_gap=jnp.concatenate([jnp.full(1, scene.min_spacing), gap]),
            driver=driver,
            ego_leader=jnp.zeros(n, bool),
        )
        # Flowing cars start no faster than the road ahead allows: turns, red lines and, in
        # the ego's lane, the ego itself (a standing leader at reset as far as spawning goes).
        behind_ego = in_ego_lane & (s < s_ego)
        ego_gap = s_ego - s - 0.5 * (ego_p.length + scene.vehicle_length)
        v_ego = idm.safe_speed(ego_gap, ego.speed, flow_driver.min_gap,
                               flow_driver.time_headway, flow_driver.comfort_decel)
        v_road = spawn_speed_limit(layout, veh, jnp.asarray(signals), traffic)[1:]
        v_free = jnp.where(traffic.safe_spawn,
                           jnp.where(behind_ego, jnp.minimum(v_road, v_ego), v_road), v0)
        flow_speed = chain_start_speeds(s, v_free, scene.vehicle_length, flow_driver,
                                        traffic.safe_spawn)
        veh = eqx.tree_at(lambda v: v.speed, veh, veh.speed.at[1:].set(flow_speed))
        return ego, veh, Task(start_lane=start_lane, blocked_lane=blocked)

    def targets(self, layout: Layout, ego: EgoState, veh: Vehicles, task: Task,
                observation: str = "paper"):
        """(idx, present), shape (3,): ego-lane leader, adjacent leader, adjacent follower
        of the ego's nearest lane, or with observation 'task_lanes' of the start lane."""
        own = task.start_lane if observation == "task_lanes" else ego_lane(layout, ego)
        lead, lead_ok, _, _ = lane_neighbours(layout, ego, veh, own)
        adj_lead, adj_lead_ok, adj_follow, adj_follow_ok = lane_neighbours(
            layout, ego, veh, 1 - own)
        idx = jnp.stack([lead, adj_lead, adj_follow]).astype(jnp.int32)
        return idx, jnp.stack([lead_ok, adj_lead_ok, adj_follow_ok])

    def conflict_gaps(self, layout: Layout, ego: EgoState, veh: Vehicles, idx):
        """Where the ego meets cars `idx` (3,) [m]: (car_gap, ego_gap).

        car_gap: the car's centre ahead of the ego's along the road (negative behind);
        ego_gap: the ego's lateral distance to the centre of the car's lane, so 0 for a car
        in the ego's lane and about one lane width for the adjacent lane before a change.
        """
        x, y, _ = pose_on_route(layout.routes, veh.route[idx], veh.s[idx])
        lane = jnp.where(jnp.abs(x - lane_centre_x(layout, 0))
                         <= jnp.abs(x - lane_centre_x(layout, 1)), 0, 1)
        return y - ego.y, jnp.abs(ego.x - lane_centre_x(layout, lane))

    def success(self, layout: Layout, ego: EgoState, goal_distance, heading_tol):
        past = ego.y > layout.box_half + goal_distance
        in_exit = (ego.x > 0.0) & (ego.x < 2.0 * layout.lane_width)
        aligned = jnp.abs(wrap_angle(ego.heading - jnp.pi / 2)) < heading_tol
        return past & in_exit & aligned

    def lane_deviation(self, layout: Layout, ego: EgoState, task: Task):
        return jnp.abs(ego.x - lane_centre_x(layout, ego_lane(layout, ego)))


GO_STRAIGHT_SCENARIO = register(GoStraight())
