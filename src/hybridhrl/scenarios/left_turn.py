"""Left turn (the paper's Car 1): turn left across oncoming traffic at a permissive green.

Ego: inner lane of the south arm, random distance to the stop line and speed, nothing ahead.
Background: southbound cars from the north arm in both lanes (mostly straight; inner-lane cars
turn left and outer-lane cars turn right with small probabilities), random spacing and speeds;
they re-enter upstream after leaving, so the flow lasts the whole episode.
Goal: the inner westbound exit lane.

Target roles: the three straight oncoming cars nearest to their conflict point with the ego's
turn path that have not yet cleared it, nearest first. The `conflict` observation also ranks
the oncoming left-turners: their arc passes the ego's in the middle of the box, 0.66 lane widths
apart centre to centre, so two cars side by side there clear each other by well under a metre.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.scenarios.base import (
    ALL_GREEN,
    NO_LANE,
    NUM_TARGETS,
    SceneParams,
    Task,
    chain_start_speeds,
    nearest_by,
    register,
    scene_drivers,
    spaced_chain,
    uses_conflict_gaps,
    without_overlaps,
)
from hybridhrl.sim.bicycle import EgoParams, EgoState, make_ego
from hybridhrl.sim.layout import (
    LEFT_TURN,
    NORTH,
    RIGHT_TURN,
    ROUTES_PER_ARM,
    SOUTH,
    STRAIGHT_INNER,
    STRAIGHT_OUTER,
    Layout,
    jax_tree_take,
    project_to_route,
    route_id,
    wrap_angle,
)
from hybridhrl.sim.traffic import spawn_speed_limit
from hybridhrl.sim.vehicles import Vehicles

EGO_ROUTE = route_id(SOUTH, LEFT_TURN)
CLEARED_MARGIN = 3.0  # [m] a car counts as past the conflict point this far beyond it


def conflict_y(layout: Layout, lane_index):
    """y [m] where the ego's turn arc crosses the southbound lane `lane_index` (0 inner)."""
    w, h = layout.lane_width, layout.box_half
    x_lane = -(lane_index + 0.5) * w
    radius = h + 0.5 * w
    return -h + jnp.sqrt(jnp.maximum(radius**2 - (x_lane + h) ** 2, 0.0))


def ego_conflict_s(layout: Layout, lane_index):
    """Arc length along the ego's turn route of its conflict point with `lane_index` [m]."""
    w, h = layout.lane_width, layout.box_half
    radius = h + 0.5 * w
    x_lane = -(lane_index + 0.5) * w
    angle = jnp.arccos(jnp.clip((x_lane + h) / radius, -1.0, 1.0))  # from +x around (-H, -H)
    r = jax_tree_take(layout.routes, EGO_ROUTE)
    return r.len_entry + radius * angle


def passing_s(layout: Layout):
    """Arc length where two opposing left turns pass closest, the middle of either arc [m]."""
    r = jax_tree_take(layout.routes, EGO_ROUTE)
    return r.len_entry + 0.25 * jnp.pi * r.radius


def conflict_distance(layout: Layout, veh: Vehicles, turners: bool = False):
    """Distance of each car's centre to its conflict point with the ego path [m], shape (N,).

    Positive while approaching. The straight cars from the north arm cross the ego's turn;
    with `turners` the north arm's left-turners count too, their conflict point being where
    they pass the ego's arc (`passing_s`). Every other slot gets +inf-like FREE distance and
    `crosses` False.

    Returns (distance, crosses).
    """
    kind = veh.route % ROUTES_PER_ARM
    arm = veh.route // ROUTES_PER_ARM
    straight = (kind == STRAIGHT_INNER) | (kind == STRAIGHT_OUTER)
    turning = (kind == LEFT_TURN) & turners
    crosses = veh.valid & (arm == NORTH) & (straight | turning)
    lane = jnp.where(kind == STRAIGHT_OUTER, 1, 0)
    s_conf = jnp.where(turning, passing_s(layout), layout.arm_length - conflict_y(layout, lane))
    return jnp.where(crosses, s_conf - veh.s, 1e4), crosses


class LeftTurn:
    name = "left_turn"

    def init_scene(self, key, layout: Layout, scene: SceneParams, ego_p: EgoParams, traffic,
                   num_vehicles: int, signals=ALL_GREEN):
        k_d, k_v, k_chain0, k_chain1, k_turn, k_speed, k_front = jax.random.split(key, 7)
        w = layout.lane_width
        dist = jax.random.uniform(k_d, (), minval=scene.ego_distance_min,
                                  maxval=scene.ego_distance_max)
        speed = jax.random.uniform(k_v, (), minval=scene.ego_speed_min, maxval=scene.ego_speed_max)
        ego = make_ego(0.5 * w, -(layout.stop_line + dist + 0.5 * ego_p.length), jnp.pi / 2, speed)

        n = num_vehicles
        per_lane = (n + 1) // 2
        lane = jnp.arange(n) % 2
        rank = jnp.arange(n) // 2
        r_straight = jax_tree_take(layout.routes, route_id(NORTH, STRAIGHT_INNER))
        far_end = r_straight.len_entry + r_straight.len_mid + traffic.leave_after
        mean = 1000.0 / jnp.maximum(scene.density, 1e-3)
        fronts = far_end - jax.random.uniform(k_front, (2,), maxval=mean)
        s0, g0 = spaced_chain(k_chain0, per_lane, fronts[0], scene)
        s1, g1 = spaced_chain(k_chain1, per_lane, fronts[1], scene)
        s = jnp.where(lane == 0, s0[rank], s1[rank])
        gap = jnp.where(lane == 0, g0[rank], g1[rank])
        turns = jax.random.uniform(k_turn, (n,)) < jnp.where(
            lane == 0, scene.turn_left_prob, scene.turn_right_prob
        )
        kind = jnp.where(lane == 0, jnp.where(turns, LEFT_TURN, STRAIGHT_INNER),
                         jnp.where(turns, RIGHT_TURN, STRAIGHT_OUTER))
        v0, driver = scene_drivers(k_speed, traffic, n)
        veh = Vehicles(
            route=(NORTH * ROUTES_PER_ARM + kind).astype(jnp.int32),
            s=s,
            speed=v0,
            accel=jnp.zeros(n),
            desired_speed=v0,
            length=jnp.full(n, 1.0) * scene.vehicle_length,
            width=jnp.full(n, 1.0) * scene.vehicle_width,
            valid=s >= 0.5 * scene.vehicle_length,  # the whole car inside the arm
            held=jnp.zeros(n, bool),
            recycle=jnp.ones(n, bool),
            entry_gap=gap,
            driver=driver,
            ego_leader=jnp.zeros(n, bool),
        )
        v_free = jnp.where(traffic.safe_spawn,
                           spawn_speed_limit(layout, veh, jnp.asarray(signals), traffic), v0)
        speed = chain_start_speeds(s, v_free, scene.vehicle_length, driver, traffic.safe_spawn)
        veh = eqx.tree_at(lambda v: (v.speed, v.valid), veh,
                          (speed, without_overlaps(layout, veh)))
        task = Task(start_lane=jnp.int32(0), blocked_lane=jnp.int32(NO_LANE))
        return ego, veh, task

    def targets(self, layout: Layout, ego: EgoState, veh: Vehicles, task: Task,
                observation: str = "paper"):
        """(idx, present), shape (3,): nearest straight oncoming cars not past the conflict
        (and left-turners for the `conflict` observations)."""
        dist, crosses = conflict_distance(layout, veh, turners=uses_conflict_gaps(observation))
        approaching = crosses & (dist > -(0.5 * veh.length + CLEARED_MARGIN))
        return nearest_by(dist, approaching, NUM_TARGETS)

    def conflict_gaps(self, layout: Layout, ego: EgoState, veh: Vehicles, idx):
        """Distances to the conflict points of cars `idx` (3,) [m]: (car_gap, ego_gap).

        car_gap: the car's centre to its conflict point with the ego's turn path, along its
        route (negative once past); ego_gap: the ego's centre to the same point along the
        turn path (negative once past). Which lane a car is in decides where the ego meets it;
        an opposing left-turner meets it in the middle of the arc (`passing_s`).
        """
        dist, _ = conflict_distance(layout, veh, turners=True)
        kind = veh.route[idx] % ROUTES_PER_ARM
        lane = jnp.where(kind == STRAIGHT_OUTER, 1, 0)
        s_conf = jnp.where(kind == LEFT_TURN, passing_s(layout), ego_conflict_s(layout, lane))
        s_ego, _, _ = project_to_route(layout.routes, jnp.int32(EGO_ROUTE), ego.x, ego.y)
        return dist[idx], s_conf - s_ego

    def success(self, layout: Layout, ego: EgoState, goal_distance, heading_tol):
        w = layout.lane_width
        past = ego.x < -(layout.box_half + goal_distance)
        in_lane = jnp.abs(ego.y - 0.5 * w) < 0.5 * w
        aligned = jnp.abs(wrap_angle(ego.heading - jnp.pi)) < heading_tol
        return past & in_lane & aligned

    def lane_deviation(self, layout: Layout, ego: EgoState, task: Task):
        _, lat, _ = project_to_route(layout.routes, jnp.int32(EGO_ROUTE), ego.x, ego.y)
        return jnp.abs(lat)


LEFT_TURN_SCENARIO = register(LeftTurn())
