"""Behavior options: each one a reference path and a speed profile (DESIGN.md §3).

Indices are shared by both scenarios: 0 = conservative, 1 = proactive.

  left turn:   WAIT (0)   follows the turn path but stops at the stop line (or, once past it,
                          before the first oncoming lane, while it can still stop there);
               GO (1)     follows the turn path at a cruise speed bounded by its curvature.
               Once WAIT can reach no stopping point, both options drive GO's profile.
  go straight: FOLLOW (0) keeps the ego's current lane behind its leader (IDM-like);
               LANE_CHANGE (1) merges into the lane next to the start lane (a pure-pursuit
                          merge towards its centre) and follows its leader there.

Everything is a pure function of one scene (`EnvState`, `EnvParams`), jit- and vmap-able;
the scenario name is static (Python). Speeds from an IDM-like law are returned as the speed
the car should have after `RESPONSE_TIME`, `v + a_idm * RESPONSE_TIME`, so that the speed
controller with gain `1 / RESPONSE_TIME` reproduces the IDM acceleration.
"""

from __future__ import annotations

import jax.numpy as jnp

from hybridhrl.control.pid import ControllerParams, lookahead_distance, track_waypoint
from hybridhrl.scenarios import go_straight as gs
from hybridhrl.scenarios import left_turn as lt
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim import idm
from hybridhrl.sim.layout import Layout, pose_on_route, project_to_route
from hybridhrl.sim.vehicles import vehicle_poses

CONSERVATIVE = 0
PROACTIVE = 1
NUM_OPTIONS = 2
OPTION_NAMES = {"left_turn": ("WAIT", "GO"), "go_straight": ("FOLLOW", "LANE_CHANGE")}

RESPONSE_TIME = 1.0  # [s] horizon turning an IDM acceleration into a target speed
CRUISE_SPEED = 10.0  # [m/s] free-road speed of GO / FOLLOW / LANE_CHANGE
TURN_LATERAL_ACCEL = 3.0  # [m/s^2] bounds the speed on the turn arc: v = sqrt(a R)
PROFILE_DECEL = 2.0  # [m/s^2] comfortable deceleration used to slow down before the turn
STOP_GAP = 0.5  # [m] WAIT stops its front bumper this far before the stopping point
BOX_STOP_MARGIN = 5.5  # [m] WAIT's in-box stopping point: this far before the lane-0 conflict
STOP_OVERSHOOT = 1.0  # [m] a stopping point still holds this far past it
STOPPABLE_DECEL = 6.0  # [m/s^2] a stopping point is skipped when stopping needs more than this
LANE_CHANGE_LOOKAHEAD = 9.0  # [m] look-ahead of the merge at speed (smoothness)
LANE_CHANGE_TIME = 1.2  # [s] below LANE_CHANGE_LOOKAHEAD / this speed the merge looks ahead
#                        this many seconds (at least ControllerParams.merge_lookahead_min)
CORRIDOR_MARGIN = 0.3  # [m] lateral clearance under which a car counts as in the ego's way

def ego_idm(ctrl: ControllerParams) -> idm.IDMParams:
    """Ego car-following law (IDM) of FOLLOW and LANE_CHANGE."""
    return idm.IDMParams(max_accel=2.0, comfort_decel=3.0, max_decel=7.0,
                         min_gap=ctrl.follow_min_gap, time_headway=1.2, delta=4.0)


# While merging: cars still in the ego's corridor only stop it at the last moment.
MERGE_IDM = idm.IDMParams(max_accel=2.0, comfort_decel=3.0, max_decel=7.0, min_gap=0.3,
                          time_headway=0.2, delta=4.0)
STOP_IDM = idm.IDMParams(max_accel=2.0, comfort_decel=2.5, max_decel=7.0, min_gap=STOP_GAP,
                         time_headway=0.5, delta=4.0)


def check_scenario(scenario_name: str) -> str:
    """Canonical scenario name ('left_turn' / 'go_straight'); ValueError otherwise."""
    name = canonical_name(scenario_name)
    if name not in OPTION_NAMES:
        raise ValueError(f"scenario = {scenario_name!r} is not allowed; choose one of "
                         f"{sorted(OPTION_NAMES)}")
    return name


def _idm_target(v, v0, gap, lead_speed, p: idm.IDMParams):
    acc = idm.idm_acceleration(v, v0, gap, v - lead_speed, p)
    return jnp.clip(v + acc * RESPONSE_TIME, 0.0, v0)


# ---------------------------------------------------------------------------- left turn
def turn_s(layout: Layout, ego):
    """Arc length of the ego's centre along its turn route [m]."""
    s, _, _ = project_to_route(layout.routes, jnp.int32(lt.EGO_ROUTE), ego.x, ego.y)
    return s


def turn_speed_limit(layout: Layout):
    """Largest speed on the turn arc [m/s]."""
    r = layout.routes
    radius = r.radius[lt.EGO_ROUTE]
    return jnp.minimum(CRUISE_SPEED, jnp.sqrt(TURN_LATERAL_ACCEL * radius))


def go_speed(layout: Layout, ego, env_params):
    """GO profile: cruise, slowing at PROFILE_DECEL to the arc speed before the arc [m/s]."""
    r = layout.routes
    s = turn_s(layout, ego)
    arc_start = r.len_entry[lt.EGO_ROUTE]
    arc_end = arc_start + r.len_mid[lt.EGO_ROUTE]
    v_arc = turn_speed_limit(layout)
    d = jnp.maximum(arc_start - (s + 0.5 * env_params.ego.length), 0.0)
    v = jnp.minimum(CRUISE_SPEED, jnp.sqrt(v_arc**2 + 2.0 * PROFILE_DECEL * d))
    return jnp.where(s > arc_end, CRUISE_SPEED, v)


def wait_stop_points(layout: Layout):
    """Arc lengths [m] where WAIT may hold the front bumper: stop line, before lane 0."""
    s_line = layout.arm_length - layout.stop_line
    s_box = lt.ego_conflict_s(layout, 0) - BOX_STOP_MARGIN
    return jnp.stack([s_line, s_box])


def wait_stop_gap(layout: Layout, ego, env_params):
    """Gap [m] from the front bumper to the first stopping point still ahead and reachable
    (`idm.FREE_GAP` when none is: WAIT then drives GO's profile), and whether there is one."""
    s_front = turn_s(layout, ego) + 0.5 * env_params.ego.length
    gap = wait_stop_points(layout) - s_front
    need = ego.speed**2 / (2.0 * jnp.maximum(gap, 1e-3))
    usable = (gap > -STOP_OVERSHOOT) & ((need <= STOPPABLE_DECEL) | (ego.speed < 0.5))
    return jnp.min(jnp.where(usable, jnp.maximum(gap, 0.0), idm.FREE_GAP)), jnp.any(usable)


def wait_speed(layout: Layout, ego, env_params):
    """WAIT profile: stop at the first stopping point still ahead and reachable [m/s]."""
    gap_first, _ = wait_stop_gap(layout, ego, env_params)
    v0 = go_speed(layout, ego, env_params)
    return _idm_target(ego.speed, v0, gap_first + STOP_GAP, 0.0, STOP_IDM)


# ---------------------------------------------------------------------------- go straight
def target_lane(scenario_option, env_state, layout: Layout):
    """Lane (0 inner, 1 outer) the go-straight option steers to, int32."""
    own = gs.ego_lane(layout, env_state.ego)
    other = 1 - env_state.task.start_lane
    return jnp.where(scenario_option == PROACTIVE, other, own).astype(jnp.int32)


def lane_leader(layout: Layout, env_state, env_params, lane):
    """Nearest northbound car ahead in `lane` or in the ego's corridor.

    Returns (gap_lane, speed_lane, gap_corr, speed_corr): bumper gaps [m] (FREE_GAP when none)
    and the leaders' northward speeds [m/s] for the lane and for the ego's own corridor.
    """
    ego, veh = env_state.ego, env_state.vehicles
    x, y, h = vehicle_poses(layout, veh)
    north = jnp.cos(h - jnp.pi / 2) > gs.NORTHBOUND_COS
    dy = y - ego.y
    gap = dy - 0.5 * (env_params.ego.length + veh.length)
    ahead = veh.valid & north & (dy > 0.0)
    in_lane = jnp.abs(x - gs.lane_centre_x(layout, lane)) < 0.5 * layout.lane_width
    in_corr = jnp.abs(x - ego.x) < 0.5 * (env_params.ego.width + veh.width) + CORRIDOR_MARGIN
    v_north = veh.speed * jnp.sin(h)
    g_lane = jnp.where(ahead & in_lane, gap, idm.FREE_GAP)
    g_corr = jnp.where(ahead & in_corr, gap, idm.FREE_GAP)
    i, j = jnp.argmin(g_lane), jnp.argmin(g_corr)
    return g_lane[i], v_north[i], g_corr[j], v_north[j]


def straight_speed(option, layout: Layout, env_state, env_params, ctrl: ControllerParams):
    """FOLLOW / LANE_CHANGE speed profile (IDM behind the leaders) [m/s]."""
    ego = env_state.ego
    lane = target_lane(option, env_state, layout)
    g_lane, v_lane, g_corr, v_corr = lane_leader(layout, env_state, env_params, lane)
    v_follow = _idm_target(ego.speed, CRUISE_SPEED, jnp.minimum(g_lane, g_corr),
                           jnp.where(g_lane <= g_corr, v_lane, v_corr), ego_idm(ctrl))
    v_lane_only = _idm_target(ego.speed, CRUISE_SPEED, g_lane, v_lane, ego_idm(ctrl))
    v_corr_merge = _idm_target(ego.speed, CRUISE_SPEED, g_corr, v_corr, MERGE_IDM)
    v_merge = jnp.minimum(v_lane_only, v_corr_merge)
    return jnp.where(option == PROACTIVE, v_merge, v_follow)


# ---------------------------------------------------------------------------- public API
def reference_path_point(scenario_name: str, option, env_state, env_params, lookahead,
                         ctrl: ControllerParams | None = None):
    """Point (x, y, heading) on the option's reference path `lookahead` m ahead of the ego."""
    ctrl = ControllerParams() if ctrl is None else ctrl
    name = check_scenario(scenario_name)
    layout = layout_of(env_params)
    ego = env_state.ego
    if name == "left_turn":
        s = turn_s(layout, ego)
        return pose_on_route(layout.routes, jnp.int32(lt.EGO_ROUTE), s + lookahead)
    lane = target_lane(option, env_state, layout)
    merge_ahead = jnp.minimum(LANE_CHANGE_LOOKAHEAD, jnp.maximum(ctrl.merge_lookahead_min,
                                                                 LANE_CHANGE_TIME * ego.speed))
    ahead = jnp.where(option == PROACTIVE, jnp.maximum(lookahead, merge_ahead), lookahead)
    x = gs.lane_centre_x(layout, lane)
    return x, ego.y + ahead, jnp.full_like(ego.y, jnp.pi / 2)


def option_target_speed(scenario_name: str, option, env_state, env_params,
                        ctrl: ControllerParams | None = None):
    """Target speed [m/s] of the option's speed profile at the current state."""
    ctrl = ControllerParams() if ctrl is None else ctrl
    name = check_scenario(scenario_name)
    layout = layout_of(env_params)
    ego = env_state.ego
    option = jnp.asarray(option, jnp.int32)
    if name == "left_turn":
        return jnp.where(option == PROACTIVE, go_speed(layout, ego, env_params),
                         wait_speed(layout, ego, env_params))
    return straight_speed(option, layout, env_state, env_params, ctrl)


def option_action(scenario_name: str, option, env_state, env_params,
                  ctrl: ControllerParams | None = None):
    """Action (2,) of the controller executing `option`: pure pursuit on its reference path
    at a speed-dependent look-ahead, speed loop on its speed profile."""
    ctrl = ControllerParams() if ctrl is None else ctrl
    ego = env_state.ego
    ld = lookahead_distance(ego, ctrl)
    x, y, _ = reference_path_point(scenario_name, option, env_state, env_params, ld, ctrl)
    v = option_target_speed(scenario_name, option, env_state, env_params, ctrl)
    return track_waypoint(ego, jnp.stack([x, y, v]), env_params.ego, ctrl, env_params.dt)


def option_waypoint(scenario_name: str, option, env_state, env_params, lookahead,
                    ctrl: ControllerParams | None = None):
    """The option's own waypoint (3,) = (x, y, target speed)."""
    x, y, _ = reference_path_point(scenario_name, option, env_state, env_params, lookahead,
                                   ctrl)
    v = option_target_speed(scenario_name, option, env_state, env_params, ctrl)
    return jnp.stack([x, y, v]).astype(jnp.float32)


__all__ = [
    "CONSERVATIVE",
    "NUM_OPTIONS",
    "OPTION_NAMES",
    "PROACTIVE",
    "option_action",
    "option_target_speed",
    "option_waypoint",
    "reference_path_point",
]
