"""What every scenario provides, and the randomization knobs they share."""

from __future__ import annotations

from typing import Protocol

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl._checks import check_choice, check_range
from hybridhrl.sim import idm
from hybridhrl.sim.bicycle import EgoParams, EgoState
from hybridhrl.sim.collision import boxes_overlap
from hybridhrl.sim.drivers import Drivers, desired_speed_bounds, draw_drivers
from hybridhrl.sim.layout import Layout, make_layout
from hybridhrl.sim.signal import GREEN
from hybridhrl.sim.vehicles import Vehicles, vehicle_poses

NUM_TARGETS = 3
NO_LANE = -1
SCENE_DRIVERS = 0x0D20  # `random_words` salt of the initial scene's drivers (the scene key's
# own draws stay untouched)
ALL_GREEN = (GREEN, GREEN, GREEN, GREEN)  # arm signals when a caller gives none
CONFLICT_MODES = ("conflict", "conflict_time")  # observations built on Scenario.conflict_gaps


def uses_conflict_gaps(observation: str) -> bool:
    """Whether observation mode `observation` needs the conflict-point distances (and, in the
    left turn, the opposing left-turners among the targets)."""
    return observation in CONFLICT_MODES


class SceneParams(eqx.Module):
    """Randomization of the initial scene (both scenarios read the fields they need)."""

    density: float = 40.0  # background vehicles per km per lane [veh/km]
    # Smallest centre-to-centre spacing of consecutive cars [m]: more than a car length plus
    # the smallest IDM minimum gap (checked in EnvParams). Desired speeds and the other driver
    # parameters are drawn from TrafficParams.drivers.
    min_spacing: float = 10.0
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
        check_range(o, "vehicle_length", self.vehicle_length, 0.0, 20.0, low_open=True)
        check_range(o, "min_spacing", self.min_spacing, _concrete_or(self.vehicle_length, 0.0),
                    low_open=True)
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


def _concrete_or(value, fallback):
    """`value` unless it is a tracer (inside jit/vmap), then `fallback`."""
    return fallback if isinstance(value, jax.core.Tracer) else value


class Task(eqx.Module):
    """Per-episode facts the scenario fixed at reset (scalars per scene)."""

    start_lane: jnp.ndarray  # int32, ego's incoming lane at reset (0 inner, 1 outer)
    blocked_lane: jnp.ndarray  # int32, blocked incoming lane, NO_LANE when none


class Scenario(Protocol):
    """Static description of a scenario; all methods are pure functions of one scene."""

    name: str

    def init_scene(
        self, key, layout: Layout, scene: SceneParams, ego: EgoParams, traffic,
        num_vehicles: int, signals=ALL_GREEN,
    ) -> tuple[EgoState, Vehicles, Task]:
        """The initial scene; `signals` (4,) are the arm signals at t = 0 (spawned cars can
        stop at a red line)."""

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


def scene_drivers(key, traffic, num: int):
    """Desired speeds (num,) and `Drivers` of the initial scene's `num` slots.

    The desired speeds use `key` itself (as before drivers had more than a desired speed);
    the other quantities `random_words` of it, which leave its own draws untouched.
    """
    lo, hi = desired_speed_bounds(traffic.drivers)
    v0 = jax.random.uniform(key, (num,), minval=lo, maxval=hi)
    return v0, draw_drivers(key, SCENE_DRIVERS, traffic.drivers, traffic.idm, num)


def _shift(x, k: int, fill):
    """x moved `k` places back along its last axis, the first `k` entries `fill`."""
    m = x.shape[-1]
    head = jnp.full(x.shape[:-1] + (min(k, m),), fill, x.dtype)
    return jnp.concatenate([head, x[..., :max(m - k, 0)]], axis=-1)


def chain_start_speeds(s, v_free, length, driver: Drivers, safe, lanes: int = 2):
    """Start speeds of cars in `lanes` interleaved chains (slot i follows slot i - lanes in
    its lane, the first `lanes` slots lead), shape (m,) [m/s].

    Every car starts at most at `v_free` and at a speed its bumper gap to the car ahead can
    follow with: the equilibrium gap s0 + v T, v <= (gap - s0) / T. With `safe` the gap also
    covers the difference of the two braking distances at the driver's comfortable
    deceleration (`idm.safe_speed`), against the car ahead at its own start speed (settled
    front to back). Without the braking term, fast cars start a few metres behind slow ones
    and brake at their limit in the first step.
    """
    m = s.shape[-1]
    gap = _shift(s, lanes, jnp.inf) - s - length  # bumper gap to the car ahead [m]
    # Times the reciprocal: the bits of the shared-constant version (XLA rewrites a division
    # by a scalar so).
    legacy = jnp.minimum(v_free, jnp.maximum(gap - driver.min_gap, 0.0)
                         * (1.0 / jnp.maximum(driver.time_headway, 1e-3)))

    def settle(_, v):
        v_ahead = _shift(v, lanes, jnp.inf)
        return jnp.minimum(v_free, idm.safe_speed(gap, v_ahead, driver.min_gap,
                                                  driver.time_headway, driver.comfort_decel))

    settled = jax.lax.fori_loop(0, -(-m // lanes), settle, v_free)
    return jnp.where(safe, settled, legacy)


def without_overlaps(layout: Layout, veh: Vehicles):
    """Valid mask with every car removed whose box overlaps a valid car in a lower slot,
    shape (N,): no two remaining cars overlap.

    Spacing along the routes keeps straight chains apart, but long or wide cars in the tight
    turns of narrow lanes (a right turn's radius is half a lane) sweep over their neighbours.
    A removed car that recycles waits to re-enter. One (N, N) box test per scene at reset.
    """
    x, y, h = vehicle_poses(layout, veh)
    col, row = (lambda a: a[None, :]), (lambda a: a[:, None])
    hit = boxes_overlap(row(x), row(y), row(h), row(veh.length), row(veh.width),
                        col(x), col(y), col(h), col(veh.length), col(veh.width))
    n = veh.s.shape[-1]
    lower = jnp.tril(jnp.ones((n, n), bool), k=-1)  # (i, j): j < i
    return veh.valid & ~jnp.any(hit & lower & col(veh.valid), axis=1)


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
