"""Scripted scenes for the controller and rule tests (edit a reset state with tree_at)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.sim.bicycle import make_ego
from hybridhrl.sim.layout import NORTH, ROUTES_PER_ARM, SOUTH, STRAIGHT_INNER, STRAIGHT_OUTER


def base(scenario, **overrides):
    env = IntersectionEnv(scenario)
    params = default_params(scenario, **overrides)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    return env, params, state


def with_ego(state, x, y, heading=jnp.pi / 2, speed=0.0):
    return eqx.tree_at(lambda s: s.ego, state, make_ego(x, y, heading, speed))


def with_cars(state, routes, s, speeds, held=None, recycle=False):
    """Replace the background cars by cars on `routes` at arc lengths `s` (rest invalid)."""
    veh = state.vehicles
    n = veh.s.shape[0]
    k = len(routes)
    pad = lambda vals, fill: jnp.concatenate(  # noqa: E731
        [jnp.asarray(vals, veh.s.dtype), jnp.full(n - k, fill, veh.s.dtype)])
    held = [False] * k if held is None else held
    new = eqx.tree_at(
        lambda v: (v.route, v.s, v.speed, v.desired_speed, v.valid, v.held, v.recycle, v.accel),
        veh,
        (
            jnp.concatenate([jnp.asarray(routes, jnp.int32), jnp.zeros(n - k, jnp.int32)]),
            pad(s, 0.0),
            pad(speeds, 0.0),
            jnp.maximum(pad(speeds, 10.0), 1.0),
            jnp.arange(n) < k,
            jnp.concatenate([jnp.asarray(held, bool), jnp.zeros(n - k, bool)]),
            jnp.full(n, recycle),
            jnp.zeros(n),
        ),
    )
    return eqx.tree_at(lambda st: st.vehicles, state, new)


def no_cars(state):
    veh = state.vehicles
    veh = eqx.tree_at(lambda v: (v.valid, v.recycle), veh,
                      (jnp.zeros_like(veh.valid), jnp.zeros_like(veh.recycle)))
    return eqx.tree_at(lambda st: st.vehicles, state, veh)


def with_task(state, start_lane, blocked_lane):
    return eqx.tree_at(lambda s: (s.task.start_lane, s.task.blocked_lane), state,
                       (jnp.int32(start_lane), jnp.int32(blocked_lane)))


ONCOMING_INNER = NORTH * ROUTES_PER_ARM + STRAIGHT_INNER
ONCOMING_OUTER = NORTH * ROUTES_PER_ARM + STRAIGHT_OUTER
NORTHBOUND = (SOUTH * ROUTES_PER_ARM + STRAIGHT_INNER, SOUTH * ROUTES_PER_ARM + STRAIGHT_OUTER)


def run_policy(env, params, state, policy, steps):
    """Roll `policy` from `state` for `steps` steps (no reset); returns per-step arrays."""

    def body(carry, t):
        st, ps, done = carry
        out, ps2 = policy.act(jax.random.PRNGKey(0), ps, None, st, params)
        _, st2, _, term, trunc, info = env.step(jax.random.fold_in(jax.random.PRNGKey(1), t),
                                                st, out.action, params)
        keep = lambda a, b: jnp.where(done, a, b)  # noqa: E731
        st_out = jax.tree_util.tree_map(keep, st, st2)
        ps_out = jax.tree_util.tree_map(keep, ps, ps2)
        rec = {"x": st2.ego.x, "y": st2.ego.y, "heading": st2.ego.heading,
               "speed": st2.ego.speed, "option": out.option, "alive": ~done,
               "collision": info.collision & ~done, "off_road": info.off_road & ~done,
               "success": info.success & ~done, "lane_dev": info.lane_deviation}
        return (st_out, ps_out, done | term | trunc), rec

    ps = policy.init(jax.random.PRNGKey(2), None, state, params)
    _, rec = jax.lax.scan(body, (state, ps, jnp.array(False)), jnp.arange(steps))
    return rec
