"""Environment settings: static shape-fixing `EnvConfig` and numeric, vmappable `EnvParams`."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import numpy as np

from hybridhrl._checks import check_choice, check_range
from hybridhrl.scenarios.base import SCENARIO_NAMES, SceneParams, canonical_name
from hybridhrl.sim.bicycle import EgoParams
from hybridhrl.sim.drivers import EGO_HISTORY_STEPS, DriverParams
from hybridhrl.sim.idm import IDMParams
from hybridhrl.sim.signal import SignalParams
from hybridhrl.sim.traffic import TrafficParams

OBSERVATION_MODES = ("paper", "conflict", "conflict_time", "task_lanes")
MAX_VEHICLE_SLOTS = 64
LANE_MARGIN = 1.0  # [m] a lane must be this much wider than the widest car (narrower lanes put
# turning background cars onto their neighbours: overlaps in 18 % of episodes at 2.6 m)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Static settings that fix array shapes or code paths (changing one recompiles).

    Attributes:
      scenario: 'left_turn' or 'go_straight' (dashes accepted).
      max_vehicles: number of background-vehicle slots, 2..64.
      observation: 'paper' (the paper's features), 'conflict' (adds each target's and the
        ego's distance to where their paths meet), 'conflict_time' (adds to 'conflict' each
        target's time to reach that point) or 'task_lanes' (the paper's features; go
        straight's roles in the task's lanes, see `scenarios.go_straight`).
    """

    scenario: str = "left_turn"
    max_vehicles: int = 12
    observation: str = "paper"

    def __post_init__(self):
        object.__setattr__(self, "scenario", canonical_name(str(self.scenario)))
        check_choice("EnvConfig", "scenario", self.scenario, SCENARIO_NAMES)
        if not isinstance(self.max_vehicles, int) or isinstance(self.max_vehicles, bool):
            raise ValueError(f"EnvConfig.max_vehicles = {self.max_vehicles!r} must be an integer")
        check_range("EnvConfig", "max_vehicles", self.max_vehicles, 2, MAX_VEHICLE_SLOTS)
        check_choice("EnvConfig", "observation", self.observation, OBSERVATION_MODES)


class RewardParams(eqx.Module):
    """Weights of the scalar default reward and of the per-layer hybrid reward terms."""

    success_reward: float = 100.0
    collision_penalty: float = 100.0
    off_road_penalty: float = 100.0
    timeout_penalty: float = 100.0
    time_penalty: float = 0.2  # per step
    jerk_limit: float = 10.0  # [m/s^3], per axis; penalized above it
    jerk_penalty: float = 0.1  # per step and axis over the limit
    lane_deviation_penalty: float = 0.1  # per metre of lane-centre deviation and step
    unsafe_ttc: float = 1.5  # [s]; time-to-collision below this is unsafe
    unsafe_penalty: float = 0.1  # per unsafe step
    forced_brake_penalty: float = 10.0  # per step in which a car braking for the ego exceeds
    #                                   EnvParams.hard_brake

    def __check_init__(self):
        for f in dataclasses.fields(self):
            check_range("RewardParams", f.name, getattr(self, f.name), 0.0)


class EnvParams(eqx.Module):
    """Numeric knobs of the world, the scenario randomization and the reward.

    Every leaf may be a Python float or an array (for `jax.vmap` over params). Values are
    checked when the object is built in Python; inside jit/vmap they are not re-checked.
    """

    dt: float = 0.1  # simulation step [s]
    lane_width: float = 3.5  # [m]
    arm_length: float = 80.0  # centre-to-arm-end distance [m]
    stop_line_gap: float = 1.0  # stop line distance before the intersection box [m]
    max_steps: int = 300  # episode limit [steps]; reaching it is a timeout
    stuck_limit: float = 20.0  # total waiting time that counts as stuck (timeout) [s]
    wait_speed: float = 0.5  # the ego is waiting below this speed [m/s]
    goal_distance: float = 10.0  # success this far past the intersection box [m]
    goal_heading_tol: float = 0.5  # |heading error| allowed at the goal [rad]
    hard_brake: float = 4.0  # a car reacting to the ego braking harder is a forced brake [m/s^2]
    # Training only: a forced brake counts as a collision (ends the episode, outcome and
    # hybrid-reward credit of a collision). Evaluation keeps it false and reports the two apart.
    forced_brake_is_collision: bool = False
    ego: EgoParams = EgoParams()
    traffic: TrafficParams = TrafficParams()
    signal: SignalParams = SignalParams()
    scene: SceneParams = SceneParams()
    reward: RewardParams = RewardParams()

    def __check_init__(self):
        o = "EnvParams"
        check_range(o, "dt", self.dt, 0.0, 1.0, low_open=True)
        check_range(o, "lane_width", self.lane_width, 0.0, 10.0, low_open=True)
        check_range(o, "arm_length", self.arm_length, 4.0 * 10.0, 1000.0)
        check_range(o, "stop_line_gap", self.stop_line_gap, 0.0, 20.0)
        check_range(o, "max_steps", self.max_steps, 1, 1e7)
        check_range(o, "stuck_limit", self.stuck_limit, 0.0, low_open=True)
        check_range(o, "wait_speed", self.wait_speed, 0.0)
        check_range(o, "goal_distance", self.goal_distance, 0.0)
        check_range(o, "goal_heading_tol", self.goal_heading_tol, 0.0, 3.1416, low_open=True)
        check_range(o, "hard_brake", self.hard_brake, 0.0, low_open=True)
        self._check_world()

    def _check_world(self):
        """Cross-group checks: combinations that make an impossible world."""
        concrete = _concrete_all(self.dt, self.lane_width, self.ego.width, self.scene,
                                 self.traffic.idm.min_gap, self.traffic.drivers)
        if not concrete:
            return
        d, sc = self.traffic.drivers, self.scene
        # Background drivers perceive the ego through a history of EGO_HISTORY_STEPS poses.
        check_range("DriverParams", "reaction_time + reaction_time_spread",
                    np.asarray(d.reaction_time) + np.asarray(d.reaction_time_spread), 0.0,
                    (EGO_HISTORY_STEPS - 1) * np.asarray(self.dt))
        # Consecutive cars of a chain must not touch, even for the most tolerant driver.
        smallest_gap = np.asarray(self.traffic.idm.min_gap) - np.asarray(d.min_gap_spread)
        check_range("SceneParams", "min_spacing", sc.min_spacing,
                    np.max(np.asarray(sc.vehicle_length) + smallest_gap), low_open=True)
        # Lanes wider than the widest car plus a margin, and wide enough that a background car
        # turning right (radius half a lane) keeps its box out of the inner lane:
        # sqrt((w/2 + W/2)^2 + (L/2)^2) < 3w/2 - W/2, i.e. w > W/2 + sqrt(W^2/4 + L^2/8).
        widest = np.maximum(np.asarray(sc.vehicle_width), np.asarray(self.ego.width))
        half_w, half_l = 0.5 * np.asarray(sc.vehicle_width), 0.5 * np.asarray(sc.vehicle_length)
        turning = half_w + np.sqrt(half_w**2 + 0.5 * half_l**2)
        check_range("EnvParams", "lane_width", self.lane_width,
                    float(np.max(np.maximum(widest + LANE_MARGIN, turning))), 10.0,
                    low_open=True)


def _concrete_all(*trees) -> bool:
    """Whether no leaf of `trees` is a tracer (checks run only on concrete values)."""
    leaves = jax.tree_util.tree_leaves(trees)
    return not any(isinstance(x, jax.core.Tracer) for x in leaves)


# Calibration (docs/calibration.md; `hybridhrl sweep --tune --oracle`): the densities are the
# highest of the sweep at which the solvability oracle solves at least 99 % of the 500 test cases
# without forcing a hard brake, both near 450 veh/h/lane (left turn 10 veh/km/lane: 452, safely
# solvable 99.6 %; go straight 20: 443, 99.6 %). `entry_gap_mean` is tied to the density
# (1000 / density - vehicle length) so that re-entering traffic keeps the initial density.
# Episodes last up to 60 s (stuck after 50 s of waiting): with human gap acceptance a careful
# left turn may wait for a long gap. Go-straight egos start at least 15 m behind the stop line
# (where a blocker stands): closer, at up to 6 m/s, no lane change around the blocker exists.
_SCENARIO_DEFAULTS = {
    "left_turn": {"density": 10.0, "min_spacing": 8.0, "entry_gap_mean": 95.5,
                  "max_steps": 600, "stuck_limit": 50.0},
    "go_straight": {"ego_distance_min": 15.0, "ego_distance_max": 40.0, "ego_speed_max": 6.0,
                    "density": 20.0, "entry_gap_mean": 45.5, "max_steps": 600,
                    "stuck_limit": 50.0},
}


def _sub_structs(params: EnvParams):
    return {
        "ego": params.ego,
        "traffic": params.traffic,
        "idm": params.traffic.idm,
        "drivers": params.traffic.drivers,
        "signal": params.signal,
        "scene": params.scene,
        "reward": params.reward,
    }


def param_names(params: EnvParams | None = None) -> dict[str, str]:
    """Every settable field name mapped to where it lives ('' = EnvParams itself).

    Each sub-struct field is reachable as `group.field` (e.g. 'idm.max_accel'); the bare name
    also works and means the first group that has it, in the order EnvParams, ego, traffic,
    idm, drivers, signal, scene, reward (so bare 'max_accel' is the ego's; use 'idm.max_accel'
    for the background drivers' IDM centre).
    """
    params = params or EnvParams()
    names = {f.name: "" for f in dataclasses.fields(params)
             if not isinstance(getattr(params, f.name), eqx.Module)}
    for where, sub in _sub_structs(params).items():
        for f in dataclasses.fields(sub):
            if not isinstance(getattr(sub, f.name), eqx.Module):
                names.setdefault(f.name, where)
                names[f"{where}.{f.name}"] = where
    return names


def replace_params(params: EnvParams, **overrides) -> EnvParams:
    """A copy of `params` with fields replaced by flat names, e.g. density=30, dt=0.05.

    Qualified names select the group: `replace_params(p, **{"idm.max_accel": 2.0})`.
    Raises ValueError for an unknown name or a value out of range.
    """
    names = param_names(params)
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        known = sorted(n for n in names if "." not in n)
        raise ValueError(f"EnvParams has no field {unknown[0]!r}; known fields: {known} "
                         "(or 'group.field', groups ego, traffic, idm, drivers, signal, scene, "
                         "reward)")
    groups: dict[str, dict] = {}
    for key, value in overrides.items():
        field = key.split(".")[-1]
        group = groups.setdefault(names[key], {})
        if field in group:
            raise ValueError(f"EnvParams field {key!r} is given twice")
        group[field] = value
    top = groups.pop("", {})
    subs = _sub_structs(params)
    idm_new = dataclasses.replace(subs["idm"], **groups.pop("idm", {}))
    drivers_new = dataclasses.replace(subs["drivers"], **groups.pop("drivers", {}))
    traffic_new = dataclasses.replace(subs["traffic"], idm=idm_new, drivers=drivers_new,
                                      **groups.pop("traffic", {}))
    new_subs = {k: dataclasses.replace(subs[k], **v) for k, v in groups.items()}
    return dataclasses.replace(params, traffic=traffic_new, **new_subs, **top)


# The world before human-like drivers (issue 14): background cars react to the ego instantly
# and brake for it up to the physical limit, every driver has the same IDM constants, nobody
# yields late, spawns follow the equilibrium-gap rule only and cars start slowing for a turn
# 15 m before it, along a curve at their full comfortable deceleration.
# `default_params(scenario, **LEGACY_WORLD)` reproduces that world's trajectories bit for bit
# (tests/env/test_legacy_world.py), and with no forced-brake penalty its rewards too;
# densities and the other scene settings are the scenario defaults.
LEGACY_WORLD = {
    "reward.forced_brake_penalty": 0.0,
    "idm.max_accel": 1.5,
    "idm.comfort_decel": 2.0,
    "idm.max_decel": 8.0,
    "idm.min_gap": 2.0,
    "idm.time_headway": 1.5,
    "idm.delta": 4.0,
    "drivers.desired_speed": 11.0,
    "drivers.desired_speed_spread": 3.0,
    "drivers.time_headway_spread": 0.0,
    "drivers.min_gap_spread": 0.0,
    "drivers.max_accel_spread": 0.0,
    "drivers.comfort_decel_spread": 0.0,
    "drivers.reaction_time": 0.0,
    "drivers.reaction_time_spread": 0.0,
    "drivers.brake_cap": 8.0,
    "drivers.brake_cap_spread": 0.0,
    "drivers.late_yield_share": 0.0,
    "drivers.clearance_time": float("inf"),
    "traffic.safe_spawn": False,
    "traffic.crossing_yield": False,
    "traffic.ego_follow_acc": False,
    "traffic.turn_slowdown_distance": 15.0,
    "traffic.turn_decel_share": 1.0,
}


# The v1 world's scene settings: densities calibrated on the tuned rule's success rate alone
# (docs/experiments.md, Calibration), 30 s episodes.
LEGACY_SCENES = {
    "left_turn": {"density": 90.0, "min_spacing": 8.0, "entry_gap_mean": 11.0,
                  "max_steps": 300, "stuck_limit": 20.0},
    "go_straight": {"ego_distance_min": 10.0, "ego_distance_max": 40.0, "ego_speed_max": 6.0,
                    "density": 50.0, "entry_gap_mean": 15.5, "max_steps": 300,
                    "stuck_limit": 20.0},
}


def legacy_world(scenario: str) -> dict:
    """The overrides that turn `default_params(scenario)` into the v1 world (instant,
    oracle-like background drivers at the v1 densities): `default_params(s, **legacy_world(s))`
    reproduces its trajectories and rewards bit for bit."""
    name = canonical_name(scenario)
    check_choice("EnvConfig", "scenario", name, SCENARIO_NAMES)
    return {**LEGACY_SCENES[name], **LEGACY_WORLD}


def default_params(scenario: str = "left_turn", **overrides) -> EnvParams:
    """The calibrated defaults of `scenario`, with optional flat overrides."""
    name = canonical_name(scenario)
    check_choice("EnvConfig", "scenario", name, SCENARIO_NAMES)
    merged = {**_SCENARIO_DEFAULTS[name], **overrides}
    return replace_params(EnvParams(), **merged)


__all__ = [
    "EnvConfig",
    "EnvParams",
    "DriverParams",
    "EgoParams",
    "LEGACY_SCENES",
    "LEGACY_WORLD",
    "IDMParams",
    "RewardParams",
    "SceneParams",
    "SignalParams",
    "TrafficParams",
    "default_params",
    "legacy_world",
    "param_names",
    "replace_params",
]
