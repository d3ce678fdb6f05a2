"""Policies the command line can drive an episode with, by name.

`resolve_policy(name, env, params)` is the one hook: it maps a policy name (or, later, a
checkpoint path) to a `policy_fn(obs, state, key) -> action (2,) or PolicyOutput` for
`hybridhrl.env.render.rollout_frames`. Add a policy by adding an entry to `POLICIES`
(a factory `(env, params) -> policy_fn`); factories import their agent lazily. A policy_fn
may keep Python-side state for one episode: call `resolve_policy` once per episode.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

CRUISE_SPEED = {"left_turn": 7.0, "go_straight": 10.0}  # scripted target speed [m/s]
SPEED_GAIN = 0.5  # throttle per m/s of speed error
BRAKE_TTC = 2.5  # [s] the scripted driver brakes fully when any car is closer in time
LOOKAHEAD_MIN = 5.0  # [m] pure-pursuit look-ahead distance, lower bound
LOOKAHEAD_TIME = 0.8  # [s] look-ahead grows with speed


def scripted_driver(env, params) -> Callable:
    """A rule-free scripted driver (a demo, not a baseline; it need not succeed).

    It follows its nominal route by pure pursuit (left turn: the turn path; go straight: its
    start lane, or the other lane when its own is blocked), holds a moderate speed, and
    brakes fully whenever the constant-velocity time-to-collision with any car is below
    `BRAKE_TTC`. It reads the privileged state and never judges gaps.
    """
    from hybridhrl.env.env import TTC_MARGIN, layout_of
    from hybridhrl.env.observation import time_to_collision
    from hybridhrl.sim.layout import (
        LEFT_TURN,
        SOUTH,
        STRAIGHT_INNER,
        pose_on_route,
        project_to_route,
        route_id,
    )
    from hybridhrl.sim.vehicles import vehicle_poses, vehicle_velocity

    scenario = env.config.scenario
    cruise = CRUISE_SPEED[scenario]

    def route_of(task):
        if scenario == "left_turn":
            return jnp.int32(route_id(SOUTH, LEFT_TURN))
        lane = jnp.where(task.blocked_lane == task.start_lane, 1 - task.start_lane,
                         task.start_lane)
        return (route_id(SOUTH, STRAIGHT_INNER) + lane).astype(jnp.int32)

    @jax.jit
    def policy_fn(obs, state, key):
        del obs, key  # privileged and deterministic
        layout = layout_of(params)
        ego, veh = state.ego, state.vehicles
        rid = route_of(state.task)
        s, _, _ = project_to_route(layout.routes, rid, ego.x, ego.y)
        look = LOOKAHEAD_MIN + LOOKAHEAD_TIME * ego.speed
        tx, ty, _ = pose_on_route(layout.routes, rid, s + look)
        alpha = jnp.arctan2(ty - ego.y, tx - ego.x) - ego.heading
        steer = jnp.arctan2(2.0 * params.ego.wheelbase * jnp.sin(alpha), look)
        vx, vy, vh = vehicle_poses(layout, veh)
        vvx, vvy = vehicle_velocity(vh, veh.speed)
        radius = 0.5 * (params.ego.width + veh.width) + TTC_MARGIN
        ttc = time_to_collision(ego.x, ego.y, ego.speed * jnp.cos(ego.heading),
                                ego.speed * jnp.sin(ego.heading), vx, vy, vvx, vvy, radius)
        danger = jnp.any(veh.valid & (ttc < BRAKE_TTC))
        throttle = jnp.where(danger, -1.0, jnp.clip(SPEED_GAIN * (cruise - ego.speed), -1, 1))
        return jnp.stack([throttle, jnp.clip(steer / params.ego.max_steer, -1.0, 1.0)])

    return policy_fn


def random_driver(env, params) -> Callable:
    """Uniform random actions in [-1, 1]^2."""
    del env, params

    def policy_fn(obs, state, key):
        return jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)

    return policy_fn


def from_policy(policy, params) -> Callable:
    """Adapt an `agents.base.Policy` (init/act) to a policy_fn for one episode.

    The policy state lives in the closure and is re-initialized when `state.step == 0`.
    The returned policy_fn yields the `PolicyOutput` (action, option, waypoint).
    """
    import equinox as eqx

    init, act = eqx.filter_jit(policy.init), eqx.filter_jit(policy.act)
    held = {}

    def policy_fn(obs, state, key):
        key_init, key_act = jax.random.split(key)
        if "state" not in held or int(state.step) == 0:
            held["state"] = init(key_init, obs, state, params)
        out, held["state"] = act(key_act, held["state"], obs, state, params)
        return out

    return policy_fn


def rule_policy(env, params) -> Callable:
    """The rule baseline (`hybridhrl.agents.rule.RulePolicy`) with its tuned thresholds."""
    from hybridhrl.evaluate.policies import load_policy

    return from_policy(load_policy("rule", env.config.scenario), params)


# name -> factory (env, params) -> policy_fn. Learned agents and checkpoint paths are
# resolved in `resolve_policy` by the evaluation/training commands when they exist.
POLICIES: dict[str, Callable] = {
    "scripted": scripted_driver,
    "random": random_driver,
    "rule": rule_policy,
}
DEFAULT_POLICY = "scripted"


def resolve_policy(name: str | None, env, params, train_seed: int | None = None) -> Callable:
    """The policy_fn for `name` (default: the scripted driver); for a checkpoint, its training
    seed `train_seed` (default 0).

    Raises ValueError naming the allowed choices for an unknown name, and for a train_seed
    given to a policy that is not a checkpoint.
    """
    from hybridhrl.evaluate.policies import POLICY_FACTORIES, load_policy, refuse_train_seed

    name = name or DEFAULT_POLICY
    if name in POLICIES:
        refuse_train_seed(name, train_seed)
        return POLICIES[name](env, params)

    if name in POLICY_FACTORIES or not name.isidentifier():  # evaluation names, checkpoints
        return from_policy(load_policy(name, env.config.scenario, train_seed=train_seed),
                           params)
    raise ValueError(f"--policy {name!r} is unknown; choose one of {sorted(POLICIES)}")


def policy_env(name: str | None, scenario: str):
    """The env to drive `name` in: a checkpoint's own observation mode, else the paper's."""
    from hybridhrl.env import IntersectionEnv
    from hybridhrl.evaluate.policies import checkpoint_file

    observation = "paper"
    path = None if (name or DEFAULT_POLICY) in POLICIES else checkpoint_file(name)
    if path is not None and path.is_file():  # a missing file fails in `resolve_policy`
        from hybridhrl.train.checkpoint import read_header

        observation = read_header(path)["config"].get("observation", "paper")
    return IntersectionEnv(scenario, observation=observation)


def option_caption(scenario: str) -> Callable:
    """A caption_fn for rollout_frames: the option name when the policy reports one."""
    try:
        from hybridhrl.agents.options import OPTION_NAMES

        names = OPTION_NAMES[scenario]
    except (ImportError, KeyError):
        names = ("CONSERVATIVE", "PROACTIVE")

    def caption(t, out, info):
        action = jax.device_get(getattr(out, "action", out))
        throttle, steer = (round(float(a), 2) + 0.0 for a in action[:2])  # no "-0.00"
        text = f"throttle {throttle:+.2f}   steer {steer:+.2f}"
        option = getattr(out, "option", None)
        if option is not None and 0 <= int(option) < len(names):
            text = f"{names[int(option)]}   {text}"
        return text

    return caption
