"""What every scenario provides, and the randomization knobs they share."""

from __future__ import annotations

from typing import Protocol

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl._checks import check_choice, check_range
from hybridhrl.sim import idm
from hybridhrl.sim.bicycle import EgoParams, EgoState
from hybridhrl.sim.layout import Layout, make_layout
from hybridhrl.sim.vehicles import Vehicles

NUM_TARGETS = 3
NO_LANE = -1
CONFLICT_MODES = ("conflict", "conflict_time")  # observations built on Scenario.conflict_gaps


def uses_conflict_gaps(observation: str) -> bool:
    """Whether observation mode `observation` needs the conflict-point distances (and, in the
    left turn, the opposing left-turners among the targets)."""
    return observation in CONFLICT_MODES


class SceneParams(eqx.Module):
    """Randomization of the initial scene (both scenarios read the fields they need)."""

    density: float = 40.0  # background vehicles per km per lane [veh/km]
    min_spacing: float = 10.0  # smallest centre-to-centre spacing of consecutive cars [m]
    speed_min: float = 8.0  # background desired speed, lower bound [m/s]
    speed_max: float = 14.0  # background desired speed, upper bound [m/s]
    vehicle_length: float = 4.5  # [m]
    vehicle_width: float = 1.8  # [m]
    ego_distance_min: float = 5.0  # ego front bumper to stop line at reset, lower bound [m]
    ego_distance_max: float = 30.0  # upper bound [m]
    ego_speed_min: float = 0.0  # ego speed at reset, lower bound [m/s]
    ego_speed_max: float = 8.0  # upper bound [m/s]
    turn_left_prob: float = 0.1  # probability that a car in an inner lane turns left
    turn_right_prob: float = 0.1  # probability that a car in an outer lane turns right
    blocked_left_prob: float = 1.0 / 3.0  # go straight: left (inner) lane blocked
    blocked_right_prob: float = 1.0 / 3.0  # go straight: right (outer) lane blocked
    ego_clear_behind: float = 25.0  # go straight: no car this close behind the ego at reset [m]
    ego_clear_ahead: float = 12.0  # go straight: no car this close ahead of the ego at reset [m]

    def __check_init__(self):
        o = "SceneParams"
        check_range(o, "density", self.density, 0.0)
        check_range(o, "min_spacing", self.min_spacing, 1.0)
        check_range(o, "speed_min", self.speed_min, 0.0, low_open=True)
        check_range(o, "speed_max", self.speed_max, 0.0, low_open=True)
        check_range(o, "vehicle_length", self.vehicle_length, 0.0, 20.0, low_open=True)
        check_range(o, "vehicle_width", self.vehicle_width, 0.0, 3.5, low_open=True)
        check_range(o, "ego_distance_min", self.ego_distance_min, 0.0)
        check_range(o, "ego_distance_max", self.ego_distance_max, 0.0)
        check_range(o, "ego_speed_min", self.ego_speed_min, 0.0)
        check_range(o, "ego_speed_max", self.ego_speed_max, 0.0)
        for name in ("turn_left_prob", "turn_right_prob", "blocked_left_prob",
                     "blocked_right_prob"):
            check_range(o, name, getattr(self, name), 0.0, 1.0)
        check_range(o, "ego_clear_behind", self.ego_clear_behind, 0.0)
        check_range(o, "ego_clear_ahead", self.ego_clear_ahead, 0.0)


class Task(eqx.Module):
    """Per-episode facts the scenario fixed at reset (scalars per scene)."""

    start_lane: jnp.ndarray  # int32, ego's incoming lane at reset (0 inner, 1 outer)
    blocked_lane: jnp.ndarray  # int32, blocked incoming lane, NO_LANE when none


class Scenario(Protocol):
    """Static description of a scenario; all methods are pure functions of one scene."""

    name: str

    def init_scene(
        self, key, layout: Layout, scene: SceneParams, ego: EgoParams, traffic, num_vehicles: int
    ) -> tuple[EgoState, Vehicles, Task]: ...

    def targets(self, layout: Layout, ego: EgoState, veh: Vehicles, task: Task,
                observation: str = "paper"): ...

    def success(self, layout: Layout, ego: EgoState, goal_distance, heading_tol): ...

    def lane_deviation(self, layout: Layout, ego: EgoState, task: Task): ...

    def conflict_gaps(self, layout: Layout, ego: EgoState, veh: Vehicles, idx): ...


def layout_of(params) -> Layout:
    """The intersection geometry of an `EnvParams` (cheap; recomputed inside each call)."""
    return make_layout(params.lane_width, params.arm_length, params.stop_line_gap)


def spaced_chain(key, num: int, front_s, scene: SceneParams):
    """Arc lengths of `num` cars in one lane, the first at `front_s`, then upstream.

    Spacings are `min_spacing` plus an exponential with mean `1000/density - min_spacing`
    (a shifted-exponential headway model). Returns (s, gap) of shape (num,), where `gap` is
    each car's spacing to the car ahead of it.
    """
    mean = 1000.0 / jnp.maximum(scene.density, 1e-3)
    extra = jnp.maximum(mean - scene.min_spacing, 0.0)
    gaps = scene.min_spacing + jax.random.exponential(key, (num,)) * extra
    gaps = gaps.at[0].set(0.0)
    s = front_s - jnp.cumsum(gaps)
    # A car placed upstream of the route start waits to enter with that spacing.
    entry_gap = jnp.where(gaps > 0, gaps, scene.min_spacing)
    return s, entry_gap


def chain_speed_cap(s_chain, length, idm_p):
    """Highest start speed of each car of a chain (front car first) that IDM can follow with:
    its bumper gap covers the equilibrium gap s0 + v T, so v <= (gap - s0) / T [m/s].

    The front car gets no cap (inf). Starting every car at its desired speed regardless of the
    gap puts fast cars a few metres behind slow ones, which no braking limit can resolve.
    """
    spacing = jnp.concatenate([jnp.full((1,), jnp.inf), s_chain[:-1] - s_chain[1:]])
    gap = spacing - length
    return jnp.maximum(gap - idm_p.min_gap, 0.0) / jnp.maximum(idm_p.time_headway, 1e-3)


def nearest_by(key_values, mask, k: int = NUM_TARGETS):
    """Indices of the `k` smallest `key_values` among `mask`, and which of them exist."""
    big = jnp.where(mask, key_values, idm.FREE_GAP)
    neg, idx = jax.lax.top_k(-big, k)
    return idx, -neg < idm.FREE_GAP


_REGISTRY: dict[str, Scenario] = {}


def register(scenario: Scenario) -> Scenario:
    _REGISTRY[scenario.name] = scenario
    return scenario


SCENARIO_NAMES = ("left_turn", "go_straight")


def canonical_name(name: str) -> str:
    """Accept `left-turn` / `left_turn` spellings."""
    return name.replace("-", "_")


def get_scenario(name: str) -> Scenario:
    """The scenario called `name` ('left_turn' or 'go_straight'; dashes allowed)."""
    check_choice("EnvConfig", "scenario", canonical_name(name), SCENARIO_NAMES)
    # Import lazily so that both modules register themselves.
    from hybridhrl.scenarios import go_straight, left_turn  # noqa: F401

    return _REGISTRY[canonical_name(name)]
