"""The paper's rule baseline ("heuristic-based rules-enumeration"), both scenarios.

Left turn (time-to-collision rule): predict when the ego's front bumper reaches its conflict
point with each oncoming lane (accelerating at `ARRIVAL_ACCEL` towards the arc speed), and when
each straight oncoming car reaches its conflict point (constant speed). GO when, for every car
that has not cleared its conflict point (and whose lane the ego has not cleared), the arrival
times differ by more than `lt_time_gap`; else WAIT.

Go straight (slot-based gap acceptance, Baker & Dolan 2008): LANE_CHANGE when the ego's lane is
blocked ahead (a leader slower than `gs_blocked_speed` within `gs_blocked_distance`) and the
slot in the adjacent lane is large enough: the gap to the adjacent leader exceeds
`gs_gap_ahead` and the gap to the adjacent follower exceeds `gs_gap_behind` plus its closing
speed times `gs_behind_time`; else FOLLOW. A lane change, once started, is held until the ego
is centred in the target lane: re-deciding mid-merge would undo half a manoeuvre whenever the
slot estimate flickers, and the merge's speed profile already watches the target lane's leader.

The left turn re-decides every step (no hold): arrival predictions sharpen as cars approach,
and WAIT's stopping rule skips stopping points the ego can no longer reach, so a late WAIT
does not strand it in an oncoming lane.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp

from hybridhrl._io import CONFIG_DIR
from hybridhrl.agents.base import PolicyOutput, make_output
from hybridhrl.control import options
from hybridhrl.control.options import CONSERVATIVE, PROACTIVE, option_action
from hybridhrl.control.pid import ControllerParams
from hybridhrl.scenarios import go_straight as gs
from hybridhrl.scenarios import left_turn as lt
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim.layout import LEFT_TURN, ROUTES_PER_ARM, STRAIGHT_OUTER
from hybridhrl.sim.vehicles import vehicle_poses

ARRIVAL_ACCEL = 2.0  # [m/s^2] ego acceleration assumed when predicting its arrival time
MIN_SPEED = 0.1  # [m/s] floor on speeds dividing distances
LC_DONE_OFFSET = 0.3  # [m] lane change complete within this of the target lane centre
LC_DONE_HEADING = 0.1  # [rad] ... and with this heading error


class RuleThresholds(eqx.Module):
    """Numeric thresholds of the rule.

    The defaults are the tuned values of `hybridhrl/configs/rule_left_turn.json` (lt_*) and
    `hybridhrl/configs/rule_go_straight.json` (gs_*), grid-searched for the mean return on the
    tuning seeds by `hybridhrl tune` at the calibrated densities.
    """

    lt_time_gap: float = 2.8  # left turn: smallest accepted |arrival-time difference| [s]
    gs_gap_ahead: float = 10.0  # go straight: smallest gap to the adjacent leader [m]
    gs_gap_behind: float = 3.0  # go straight: smallest gap to the adjacent follower [m]
    gs_behind_time: float = 3.0  # go straight: extra gap per m/s of follower closing speed [s]
    gs_blocked_distance: float = 40.0  # go straight: a slow leader this close blocks [m]
    gs_blocked_speed: float = 1.0  # go straight: a leader slower than this blocks [m/s]


THRESHOLD_PREFIX = {"left_turn": "lt_", "go_straight": "gs_"}


def thresholds_dict(th: RuleThresholds, scenario: str | None = None) -> dict:
    """Threshold values by name; only `scenario`'s own (lt_* / gs_*) when it is given."""
    prefix = "" if scenario is None else THRESHOLD_PREFIX[canonical_name(scenario)]
    return {f.name: float(getattr(th, f.name)) for f in dataclasses.fields(th)
            if f.name.startswith(prefix)}


def tuned_preset_path(scenario: str) -> Path:
    """Where the tuned thresholds of `scenario` are shipped (hybridhrl/configs/rule_*.json)."""
    return CONFIG_DIR / f"rule_{canonical_name(scenario)}.json"


def tuned_thresholds(scenario: str, path=None) -> RuleThresholds:
    """Thresholds from the tuned preset file (the code defaults when the file is absent); only
    the scenario's own thresholds are read, the others keep their defaults."""
    path = tuned_preset_path(scenario) if path is None else Path(path)
    if not path.exists():
        return RuleThresholds()
    doc = json.loads(path.read_text())
    fields = set(thresholds_dict(RuleThresholds(), scenario))
    values = {k: float(v) for k, v in doc.get("thresholds", {}).items() if k in fields}
    return RuleThresholds(**values)


class RuleState(eqx.Module):
    """Policy state: whether a lane change is being held."""

    lane_change: jnp.ndarray  # bool


def arrival_time(distance, v, v_max, accel=ARRIVAL_ACCEL):
    """Time [s] to cover `distance` [m] from speed `v` changing speed at `accel` towards
    `v_max`, then holding it (closed form; 0 for distance <= 0)."""
    d = jnp.maximum(distance, 0.0)
    dv = v_max - v
    a = jnp.where(dv >= 0.0, accel, -accel)
    t1 = jnp.abs(dv) / accel
    d1 = 0.5 * (v + v_max) * t1
    disc = jnp.maximum(v * v + 2.0 * a * d, 0.0)
    t_ramp = (-v + jnp.sqrt(disc)) / a
    t_ramp = jnp.where(jnp.abs(dv) < 1e-6, d / jnp.maximum(v, MIN_SPEED), t_ramp)
    t_cruise = t1 + (d - d1) / jnp.maximum(v_max, MIN_SPEED)
    return jnp.where(d <= d1, t_ramp, t_cruise)


def left_turn_conflicts(env_state, env_params, turners: bool = True):
    """Arrival times at each car's conflict point, shape (N,): (t_car, t_ego, relevant). The
    north arm's straight cars cross the ego's turn; with `turners` its left-turners count too,
    their conflict point where the two arcs pass (`left_turn.passing_s`)."""
    layout = layout_of(env_params)
    ego, veh = env_state.ego, env_state.vehicles
    dist, crosses = lt.conflict_distance(layout, veh, turners=turners)
    kind = veh.route % ROUTES_PER_ARM
    lane = jnp.where(kind == STRAIGHT_OUTER, 1, 0)
    car_front = dist - 0.5 * veh.length
    car_cleared = dist < -(0.5 * veh.length + lt.CLEARED_MARGIN)
    t_car = jnp.where(car_front > 0.0, car_front / jnp.maximum(veh.speed, MIN_SPEED), 0.0)
    s_front = options.turn_s(layout, ego) + 0.5 * env_params.ego.length
    s_conf = lt.ego_conflict_s(layout, lane)
    if turners:
        s_conf = jnp.where(kind == LEFT_TURN, lt.passing_s(layout), s_conf)
    ego_cleared = s_front - s_conf > env_params.ego.length + 0.5 * veh.width + lt.CLEARED_MARGIN
    t_ego = arrival_time(s_conf - s_front, ego.speed, options.turn_speed_limit(layout))
    relevant = crosses & ~car_cleared & ~ego_cleared
    return t_car, t_ego, relevant


def left_turn_option(env_state, env_params, thresholds: RuleThresholds, turners: bool = True):
    t_car, t_ego, relevant = left_turn_conflicts(env_state, env_params, turners)
    safe = ~relevant | (jnp.abs(t_car - t_ego) > thresholds.lt_time_gap)
    return jnp.where(jnp.all(safe), PROACTIVE, CONSERVATIVE).astype(jnp.int32)


def adjacent_slot(env_state, env_params):
    """Gaps in the lane next to the ego's: (gap_ahead, gap_behind [m], follower closing [m/s]).

    Missing neighbours give a FREE gap (1e4 m)."""
    layout = layout_of(env_params)
    ego, veh = env_state.ego, env_state.vehicles
    adj = 1 - gs.ego_lane(layout, ego)
    lead, lead_ok, follow, follow_ok = gs.lane_neighbours(layout, ego, veh, adj)
    _, y, h = vehicle_poses(layout, veh)
    half = 0.5 * (env_params.ego.length + veh.length)
    gap_ahead = jnp.where(lead_ok, y[lead] - ego.y - half[lead], 1e4)
    gap_behind = jnp.where(follow_ok, ego.y - y[follow] - half[follow], 1e4)
    closing = jnp.where(follow_ok, veh.speed[follow] * jnp.sin(h[follow]) - ego.speed, 0.0)
    return gap_ahead, gap_behind, closing


def lane_blocked(env_state, env_params, thresholds: RuleThresholds):
    """True when a slow leader stands in the ego's lane within the blocking distance."""
    layout = layout_of(env_params)
    own = gs.ego_lane(layout, env_state.ego)
    g_lane, v_lane, g_corr, v_corr = options.lane_leader(layout, env_state, env_params, own)
    gap = jnp.minimum(g_lane, g_corr)
    speed = jnp.where(g_lane <= g_corr, v_lane, v_corr)
    return (gap < thresholds.gs_blocked_distance) & (speed < thresholds.gs_blocked_speed)


def go_straight_option(env_state, env_params, thresholds: RuleThresholds):
    gap_ahead, gap_behind, closing = adjacent_slot(env_state, env_params)
    need_behind = thresholds.gs_gap_behind + jnp.maximum(closing, 0.0) * thresholds.gs_behind_time
    slot_ok = (gap_ahead > thresholds.gs_gap_ahead) & (gap_behind > need_behind)
    change = lane_blocked(env_state, env_params, thresholds) & slot_ok
    return jnp.where(change, PROACTIVE, CONSERVATIVE).astype(jnp.int32)


def rule_option(scenario_name: str, env_state, env_params,
                thresholds: RuleThresholds | None = None, turners: bool = True):
    """The rule's option (int32: 0 conservative, 1 proactive) for this state, without hold;
    `turners`: the left turn also yields to the oncoming left-turners."""
    thresholds = RuleThresholds() if thresholds is None else thresholds
    if canonical_name(scenario_name) == "left_turn":
        return left_turn_option(env_state, env_params, thresholds, turners)
    options.check_scenario(scenario_name)
    return go_straight_option(env_state, env_params, thresholds)


def lane_change_done(env_state, env_params):
    """True when the ego is centred and aligned in the lane next to its start lane."""
    layout = layout_of(env_params)
    ego = env_state.ego
    x_t = gs.lane_centre_x(layout, 1 - env_state.task.start_lane)
    return (jnp.abs(ego.x - x_t) < LC_DONE_OFFSET) & (
        jnp.abs(ego.heading - jnp.pi / 2) < LC_DONE_HEADING)


class RulePolicy(eqx.Module):
    """The rule baseline under the common `Policy` interface (`agents.base`).

    `act` returns PolicyOutput(action, option, waypoint=-1) and the new `RuleState`.
    """

    scenario_name: str = eqx.field(static=True)
    thresholds: RuleThresholds
    ctrl: ControllerParams
    name: str = eqx.field(static=True, default="rule")
    # Left turn: the oncoming left-turners are conflicts too. The rule before 2026-12-21 (and
    # the v1 rule) watched only the straight cars, and every one of its 500-case collisions
    # was with a left-turner (docs/experiments.md, Where the left-turn forced brakes come from).
    turners: bool = eqx.field(static=True, default=True)

    def __init__(self, scenario_name: str, thresholds: RuleThresholds | None = None,
                 ctrl: ControllerParams | None = None, name: str = "rule",
                 turners: bool = True):
        self.scenario_name = options.check_scenario(scenario_name)
        self.thresholds = RuleThresholds() if thresholds is None else thresholds
        self.ctrl = ControllerParams() if ctrl is None else ctrl
        self.name = name
        self.turners = bool(turners)

    def init(self, key, obs, env_state, env_params) -> RuleState:
        del key, obs, env_state, env_params
        return RuleState(lane_change=jnp.array(False))

    def decide(self, policy_state: RuleState, env_state, env_params):
        """(option, new state): the rule's option with the lane-change hold applied."""
        option = rule_option(self.scenario_name, env_state, env_params, self.thresholds,
                             self.turners)
        if self.scenario_name == "left_turn":
            return option, policy_state
        done = lane_change_done(env_state, env_params)
        held = policy_state.lane_change & ~done
        option = jnp.where(held, PROACTIVE, option).astype(jnp.int32)
        new_held = (option == PROACTIVE) & ~done
        return option, RuleState(lane_change=new_held)

    def act(self, key, policy_state, obs, env_state, env_params) -> tuple[PolicyOutput, RuleState]:
        del key, obs
        option, new_state = self.decide(policy_state, env_state, env_params)
        action = option_action(self.scenario_name, option, env_state, env_params, self.ctrl)
        return make_output(action, option, -1), new_state
