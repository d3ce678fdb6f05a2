"""The look-ahead planner: a careful driver who samples futures it cannot see (DESIGN.md §6).

A causal reference between the rule (no model) and the oracle (hindsight). It sees every car's
position, speed and acceleration, but not who drives it; it knows the world's priors over
drivers and arrivals. At each decision (every `decision_every` steps, 0.5 s) until it has
committed, it samples `futures` futures (16 on the left turn, 8 on go straight) of `horizon`
seconds from the present kinematic state of every car, each with every background driver's
hidden traits redrawn from the priors (`sim.traffic.redraw_hidden`: headway, gaps,
acceleration, reaction time, braking cap, late yielding; the desired speed read from the speed
and acceleration the car shows) and fresh future arrivals (each future steps the world with
keys of its own). In each it drives the proactive plan with the options' own controllers
(`control.options.option_action`, held inside nuPlan's comfort bounds: `COMFORT_CONTROLLER`); a
future *fails* when the ego collides, leaves the road or makes a car brake harder than
`EnvParams.hard_brake`. All futures of a decision are one batched call.

The plan family is "wait j decisions, then commit" for j = 0, 1, ...; it takes the earliest
plan whose estimated risk (the share of failing futures) is at most `risk_bound`, else waits.
Since only the first decision of a plan acts before the next re-plan, the earliest acceptable
plan acts now exactly when plan j = 0 does: so each decision scores j = 0 only.

  left turn:   WAIT until the go-now plan is safe enough, then GO for good;
  go straight: FOLLOW while the own lane is clear; behind a standing blocker (the rule's
               `lane_blocked`: a car slower than 1 m/s within 40 m) hold back `hold_gap`
               metres behind it (room to steer out) until changing lanes now is safe enough,
               then LANE_CHANGE, held until centred in the target lane, then FOLLOW there.

Left turn: while it waits, a stop its rate-limited controller can no longer make (the car
starts fast a few metres before the stop line: braking that grows at 3 m/s^3 needs more road
than there is, `ramp_stop_distance`) is braked at the constant deceleration that ends at WAIT's
stopping point, harder than comfort, until the car stands or commits; otherwise WAIT would
skip the stopping point it cannot reach and roll into the conflict zone uncommitted.

It reads the privileged `env_state` (as the rule does), and needs a world it can sample: the
JAX simulator, not SUMO.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl._checks import check_range
from hybridhrl.agents.base import make_output
from hybridhrl.agents.rule import RuleThresholds, lane_blocked, lane_change_done
from hybridhrl.control.options import (
    CONSERVATIVE,
    PROACTIVE,
    check_scenario,
    option_action,
    wait_stop_gap,
)
from hybridhrl.control.pid import CONTROLLERS, STOP_SPEED, ControllerParams, accel_to_throttle
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.scenarios.base import layout_of
from hybridhrl.sim.traffic import redraw_hidden

# The options' controllers, held inside nuPlan's comfort bounds (evaluate.comfort): the
# commanded acceleration capped at 2.0 m/s^2 (bound 2.40) and changed by at most 3 m/s^3
# (bound 4.13). The defaults (no cap, 20 m/s^3) leave no left turn comfortable.
# It is the speed loop of `control.pid.CONTROLLERS["comfort"]` without its steering bounds:
# the setting the planner's committed figures were measured with.
COMFORT_CONTROLLER = ControllerParams(accel_limit=CONTROLLERS["comfort"].accel_limit,
                                      jerk_limit=CONTROLLERS["comfort"].jerk_limit)


def ramp_stop_distance(speed, accel, jerk):
    """Distance [m] a car at `speed` [m/s] and acceleration `accel` [m/s^2] needs to stop when
    its braking grows at `jerk` [m/s^3] from min(accel, 0) until it stands (closed form)."""
    a0 = jnp.minimum(accel, 0.0)
    t = (a0 + jnp.sqrt(a0**2 + 2.0 * jerk * speed)) / jerk
    return speed * t + 0.5 * a0 * t**2 - jerk * t**3 / 6.0


# Futures per decision. With 8 on the left turn a go whose futures fail 15-20 % of the time
# passes all 8 at a decision with a chance of 17-27 %, and the planner asks again every 0.5 s:
# 16 halved the left turn's forced brakes (docs/experiments.md, "Look-ahead planner"); go
# straight decides once, behind a blocker, and is at 98.8 % safe with 8.
DEFAULT_FUTURES = {"left_turn": 16, "go_straight": 8}


class LookaheadParams(eqx.Module):
    """Numeric settings of the look-ahead planner (array leaves; no recompile to change)."""

    risk_bound: float = 0.0  # [-] largest share of failing futures a plan may have
    hold_gap: float = 8.0  # go straight: gap kept behind a standing blocker while waiting [m]

    def __check_init__(self):
        check_range("LookaheadParams", "risk_bound", self.risk_bound, 0.0, 1.0, high_open=True)
        check_range("LookaheadParams", "hold_gap", self.hold_gap, 0.0, 100.0)


class LookaheadState(eqx.Module):
    """Policy state of one scene."""

    committed: jnp.ndarray  # bool, the proactive plan was taken (GO / a lane change)
    changing: jnp.ndarray  # bool, go straight: the lane change is still under way
    stopping: jnp.ndarray  # bool, left turn: braking to WAIT's stopping point past comfort


class LookaheadPlanner(eqx.Module):
    """The look-ahead planner under the `Policy` interface, a planning policy
    (`agents.base.policy_step` calls `plan` every `decision_every` steps, `act` every step)."""

    scenario_name: str = eqx.field(static=True)
    params: LookaheadParams
    ctrl: ControllerParams
    futures: int = eqx.field(static=True)  # M sampled futures per decision (DEFAULT_FUTURES)
    horizon_steps: int = eqx.field(static=True)  # H, the length of a future [steps]
    decision_every: int = eqx.field(static=True)  # [steps] between decisions
    name: str = eqx.field(static=True, default="lookahead")
    samples_world: ClassVar[bool] = True  # it steps the JAX world: no SUMO backend

    def __init__(self, scenario_name: str, params: LookaheadParams | None = None, *,
                 futures: int | None = None, horizon: float = 10.0, decision_every: int = 5,
                 dt: float = 0.1, ctrl: ControllerParams | None = None):
        self.scenario_name = check_scenario(scenario_name)
        futures = DEFAULT_FUTURES[self.scenario_name] if futures is None else futures
        self.params = LookaheadParams() if params is None else params
        self.ctrl = COMFORT_CONTROLLER if ctrl is None else ctrl
        check_range("LookaheadPlanner", "futures", futures, 1, 1024)
        check_range("LookaheadPlanner", "horizon", horizon, dt, 60.0)
        check_range("LookaheadPlanner", "decision_every", decision_every, 1, 100)
        self.futures = int(futures)
        self.horizon_steps = int(round(horizon / dt))
        self.decision_every = int(decision_every)

    def init(self, key, obs, env_state, env_params) -> LookaheadState:
        del key, obs, env_state, env_params
        return LookaheadState(committed=jnp.array(False), changing=jnp.array(False),
                              stopping=jnp.array(False))

    # ------------------------------------------------------------------ futures
    def _proactive_fails(self, key, env_state, env_params):
        """Whether the proactive plan (GO, or a lane change then FOLLOW) fails in one sampled
        future of `horizon_steps` steps from `env_state`, bool."""
        env = IntersectionEnv(self.scenario_name)
        k_traits, k_run = jax.random.split(key)
        veh = redraw_hidden(k_traits, env_state.vehicles, env_params.traffic)
        state = dataclasses.replace(env_state, vehicles=veh)

        def body(carry, t):
            state, changing, failed, done = carry
            option = jnp.where(changing, PROACTIVE, CONSERVATIVE)
            action = option_action(self.scenario_name, option, state, env_params, self.ctrl)
            _, state, _, term, trunc, info = env.step(jax.random.fold_in(k_run, t), state,
                                                      action, env_params)
            bad = info.collision | info.off_road | info.forced_brake
            if self.scenario_name == "go_straight":  # the merge ends, FOLLOW takes over
                changing = changing & ~lane_change_done(state, env_params)
            return (state, changing, failed | (bad & ~done), done | term | trunc), None

        carry = (state, jnp.array(True), jnp.array(False), jnp.array(False))
        (_, _, failed, _), _ = jax.lax.scan(body, carry, jnp.arange(self.horizon_steps))
        return failed

    def risk(self, key, env_state, env_params):
        """Estimated risk of committing now: the share of `futures` sampled futures in which
        the proactive plan fails, float32 in [0, 1]."""
        keys = jax.random.split(key, self.futures)
        fails = jax.vmap(lambda k: self._proactive_fails(k, env_state, env_params))(keys)
        return jnp.mean(fails.astype(jnp.float32))

    # ------------------------------------------------------------------ policy
    def _needs_change(self, env_state, env_params):
        """Whether the proactive plan is the one to take once safe: always on the left turn;
        on go straight, when a standing car blocks the own lane ahead."""
        if self.scenario_name == "left_turn":
            return jnp.array(True)
        return lane_blocked(env_state, env_params, RuleThresholds())

    def plan(self, key, policy_state: LookaheadState, obs, env_state, env_params):
        """Commit when the plan is wanted and its risk, on futures drawn from `key` (fresh at
        every decision), is within the bound."""
        del obs
        safe = self.risk(key, env_state, env_params) <= self.params.risk_bound
        go = (~policy_state.committed & self._needs_change(env_state, env_params) & safe)
        return dataclasses.replace(policy_state, committed=policy_state.committed | go,
                                   changing=policy_state.changing | go)

    def _stopping(self, s: LookaheadState, env_state, env_params):
        """Whether the car, waiting, must stop at WAIT's stopping point harder than its
        rate-limited controller can (latched until it stands or commits), and the constant
        deceleration [m/s^2] that stops it there."""
        ego = env_state.ego
        gap, usable = wait_stop_gap(layout_of(env_params), ego, env_params)
        late = ramp_stop_distance(ego.speed, ego.accel, self.ctrl.jerk_limit) > gap
        stopping = ~s.committed & (ego.speed > STOP_SPEED) & usable & (s.stopping | late)
        return stopping, ego.speed**2 / (2.0 * jnp.maximum(gap, 0.05))

    def act(self, key, policy_state: LookaheadState, obs, env_state, env_params):
        del key, obs
        s = policy_state
        if self.scenario_name == "left_turn":
            option = jnp.where(s.committed, PROACTIVE, CONSERVATIVE).astype(jnp.int32)
            action = option_action(self.scenario_name, option, env_state, env_params,
                                   self.ctrl)
            stopping, decel = self._stopping(s, env_state, env_params)
            brake = accel_to_throttle(-decel, env_params.ego)
            action = action.at[0].set(jnp.where(stopping, jnp.minimum(action[0], brake),
                                                action[0]))
            return make_output(action, option), dataclasses.replace(s, stopping=stopping)
        changing = s.changing & ~lane_change_done(env_state, env_params)
        option = jnp.where(changing, PROACTIVE, CONSERVATIVE).astype(jnp.int32)
        holding = ~s.committed & self._needs_change(env_state, env_params)
        gap = jnp.where(holding, self.params.hold_gap, self.ctrl.follow_min_gap)
        ctrl = eqx.tree_at(lambda c: c.follow_min_gap, self.ctrl, gap)
        action = option_action(self.scenario_name, option, env_state, env_params, ctrl)
        return make_output(action, option), dataclasses.replace(s, changing=changing)
