"""The three-layer agent's trajectory layer: a discrete grid of waypoints per option.

A candidate waypoint is the option's reference-path point a look-ahead distance ahead (fixed
`lookahead` metres, or with `lookahead_mode` 'controller' the options' controllers' own,
`control.pid.lookahead_distance`: growing with speed), shifted
sideways by a lateral offset (positive = left of the path), with a target speed that is the
option's own speed profile times a factor (or an absolute speed, see `WaypointGrid`). The PID
layer (`control.pid.track_waypoint`) turns a waypoint into throttle/brake and steering.
Candidates are ordered offset-major: index k = i_offset * len(speed_levels) + i_speed.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from hybridhrl.control import options
from hybridhrl.control.pid import ControllerParams, lookahead_distance, track_waypoint
from hybridhrl.scenarios.base import layout_of
from hybridhrl.sim.collision import box_off_road

SPEED_SCALE = 1.0  # [m/s] per metre when comparing waypoints (speed vs position distance)
LOOKAHEAD_MODES = ("fixed", "controller")


@dataclasses.dataclass(frozen=True)
class WaypointGrid:
    """Static shape of the waypoint set (changing it changes the network's output size).

    Attributes:
      lateral_offsets: offsets from the reference path [m], positive to the left.
      speed_levels: speed factors of the option's profile (relative_speed=True), or absolute
        target speeds [m/s] (relative_speed=False).
      lookahead: distance of the waypoints along the reference path [m] ('fixed' mode).
      relative_speed: how `speed_levels` is read.
      lookahead_mode: 'fixed' (`lookahead`) or 'controller': the look-ahead the options'
        controllers steer by (`lookahead_distance`: 2 m + 0.25 s x speed by default), so
        that the grid's (offset 0, factor 1) waypoint is the option's own command
        (`options.option_action`). At a crawl a fixed 8 m look-ahead steers too gently to
        pull out from behind a standing car and the car stalls there (docs/experiments.md).
      on_road: a candidate where the ego's box, standing on it along the path, would leave
        the drivable surface is moved back onto the path (offset 0, its speed kept): the
        layer cannot aim the car off the road (with the controllers' short look-ahead an
        outer offset held a few steps does; docs/experiments.md).
      margin: the greedy layer leaves the option's own waypoint (offset 0, factor 1:
        `default_waypoint`) only for a candidate whose Q-value is higher by more than this
        (in the learner's scaled reward units); 0 is the plain argmax. Learned values of
        neighbouring waypoints differ by about their estimation noise, so the plain argmax
        swaps the controller's command for a noisy one at every step (docs/experiments.md,
        "Leave the controller's waypoint only for a clear gain").
    """

    lateral_offsets: tuple = (-1.0, -0.5, 0.0, 0.5, 1.0)
    speed_levels: tuple = (0.0, 0.5, 1.0, 1.25)
    lookahead: float = 5.0
    relative_speed: bool = True
    lookahead_mode: str = "fixed"
    on_road: bool = False
    margin: float = 0.0

    def __post_init__(self):
        if self.lookahead_mode not in LOOKAHEAD_MODES:
            raise ValueError(f"WaypointGrid.lookahead_mode = {self.lookahead_mode!r} must be "
                             f"one of {list(LOOKAHEAD_MODES)}")
        if not self.lateral_offsets or not self.speed_levels:
            raise ValueError("WaypointGrid.lateral_offsets and speed_levels must be non-empty")
        if min(self.speed_levels) < 0.0:
            raise ValueError(f"WaypointGrid.speed_levels = {self.speed_levels!r} must be >= 0")
        if not self.lookahead > 0.0:
            raise ValueError(f"WaypointGrid.lookahead = {self.lookahead!r} must be > 0")
        object.__setattr__(self, "lateral_offsets", tuple(float(v) for v in self.lateral_offsets))
        object.__setattr__(self, "speed_levels", tuple(float(v) for v in self.speed_levels))
        if not self.margin >= 0.0:
            raise ValueError(f"WaypointGrid.margin = {self.margin!r} must be >= 0")
        if self.margin > 0.0 and not (self.relative_speed and holds_default_waypoint(
                self.lateral_offsets, self.speed_levels)):
            raise ValueError("WaypointGrid.margin > 0 needs the option's own waypoint among "
                             "the candidates: lateral offset 0.0 and relative speed level 1.0")


def holds_default_waypoint(lateral_offsets, speed_levels) -> bool:
    """Whether a grid of these offsets and (relative) speed levels holds the option's own
    waypoint: offset 0.0 at factor 1.0."""
    return 0.0 in lateral_offsets and 1.0 in speed_levels


def default_waypoint(grid: WaypointGrid) -> int:
    """Index of the option's own waypoint (offset 0, speed factor 1) among the candidates
    (offset-major); the grid must hold it (see `WaypointGrid.margin`)."""
    return grid.lateral_offsets.index(0.0) * len(grid.speed_levels) + grid.speed_levels.index(1.0)


def margin_argmax(q, default: int, margin: float):
    """Index (int32) of the best of `q` (K,) if it beats `q[default]` by more than `margin`,
    else `default` (with margin 0: the argmax, ties going to `default`)."""
    best = jnp.argmax(q)
    return jnp.where(q[best] - q[default] > margin, best, default).astype(jnp.int32)


def grid_lookahead(grid: WaypointGrid, env_state, ctrl: ControllerParams | None = None):
    """The look-ahead distance [m] of the grid's waypoints at the present state."""
    if grid.lookahead_mode == "fixed":
        return grid.lookahead
    return lookahead_distance(env_state.ego, ControllerParams() if ctrl is None else ctrl)


def num_waypoints(grid: WaypointGrid) -> int:
    """Number K of candidate waypoints."""
    return len(grid.lateral_offsets) * len(grid.speed_levels)


def waypoint_targets(scenario_name: str, option, env_state, env_params, grid: WaypointGrid,
                     ctrl: ControllerParams | None = None):
    """Candidate waypoints (K, 3) = (x [m], y [m], target speed [m/s]) of `option`."""
    x, y, h = options.reference_path_point(scenario_name, option, env_state, env_params,
                                           grid_lookahead(grid, env_state, ctrl), ctrl)
    v_ref = options.option_target_speed(scenario_name, option, env_state, env_params, ctrl)
    off = jnp.asarray(grid.lateral_offsets, jnp.float32)
    lev = jnp.asarray(grid.speed_levels, jnp.float32)
    px = x - jnp.sin(h) * off  # left normal of heading h is (-sin h, cos h)
    py = y + jnp.cos(h) * off
    if grid.on_road:
        ego_p = env_params.ego
        off_road = box_off_road(layout_of(env_params), px, py, h, ego_p.length, ego_p.width)
        px, py = jnp.where(off_road, x, px), jnp.where(off_road, y, py)
    speeds = lev * v_ref if grid.relative_speed else lev
    n_off, n_spd = off.shape[0], lev.shape[0]
    return jnp.stack([
        jnp.repeat(px, n_spd),
        jnp.repeat(py, n_spd),
        jnp.tile(speeds, n_off),
    ], axis=-1).astype(jnp.float32)


def waypoint_action(env_state, env_params, waypoint, ctrl: ControllerParams | None = None):
    """Action (2,) that tracks `waypoint` (3,) with the PID layer."""
    ctrl = ControllerParams() if ctrl is None else ctrl
    return track_waypoint(env_state.ego, waypoint, env_params.ego, ctrl, env_params.dt)


def nearest_waypoint(candidates, waypoint):
    """Index (int32) of the candidate nearest to `waypoint` (position [m] and speed [m/s])."""
    d = candidates - jnp.asarray(waypoint, jnp.float32)[None, :]
    dist = d[:, 0] ** 2 + d[:, 1] ** 2 + (SPEED_SCALE * d[:, 2]) ** 2
    return jnp.argmin(dist).astype(jnp.int32)


def rule_waypoint(scenario_name: str, option, env_state, env_params, grid: WaypointGrid,
                  ctrl: ControllerParams | None = None):
    """The option's own waypoint (offset 0, its profile speed) at the grid's look-ahead (3,)."""
    return options.option_waypoint(scenario_name, option, env_state, env_params,
                                   grid_lookahead(grid, env_state, ctrl),
                                   ctrl)
