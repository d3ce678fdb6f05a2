"""Calibration measurements of the traffic: flow per lane, and the calibration table (flow x
tuned-rule outcomes x oracle solvability) behind the scenario defaults (DESIGN.md §2).

    measured_flow("left_turn", params)     # veh/h/lane through the conflict lanes

The flow is counted where it matters for the ego: the two oncoming lanes at the north stop
line (left turn), the two northbound lanes at the south stop line (go straight), with the
ego held out of every route, over `episodes` episodes of `max_steps` steps from the test
cases' initial scenes (so it includes the initial platoons, as the ego sees them).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl.env.env import IntersectionEnv
from hybridhrl.evaluate.rollout import as_dynamic, case_keys
from hybridhrl.evaluate.seeds import TUNE_SEED
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim.bicycle import make_ego
from hybridhrl.sim.layout import NORTH, ROUTES_PER_ARM, SOUTH

FAR = 500.0  # [m] where the ego is parked for flow counts (off every route)
COUNT_ARM = {"left_turn": NORTH, "go_straight": SOUTH}  # arm whose stop line is counted
LANES = 2  # incoming lanes per arm


def _crossings(env, params, key, num_steps: int, arm: int):
    """Number of background cars of `arm` whose front bumper crosses its stop line."""
    layout = layout_of(params)
    s_line = layout.arm_length - layout.stop_line
    _, state = env.reset(key, params)
    state = eqx.tree_at(lambda s: s.ego, state, make_ego(FAR, FAR, 0.0, 0.0))

    def body(carry, k):
        st, n = carry
        before = st.vehicles
        _, st, _, _, _, _ = env.step(k, st, jnp.zeros(2), params)
        after = st.vehicles
        front_b = before.s + 0.5 * before.length
        front_a = after.s + 0.5 * after.length
        mine = (after.route // ROUTES_PER_ARM == arm) & before.valid & after.valid
        cross = mine & (front_b < s_line) & (front_a >= s_line) & (before.route == after.route)
        return (st, n + jnp.sum(cross)), None

    (_, n), _ = jax.lax.scan(body, (state, jnp.int32(0)), jax.random.split(key, num_steps))
    return n


@eqx.filter_jit
def _all_crossings(env, params, keys, num_steps, arm):
    return jax.vmap(lambda k: _crossings(env, params, k, num_steps, arm))(keys)


def measured_flow(scenario: str, params=None, *, episodes: int = 200,
                  seed: int = TUNE_SEED) -> float:
    """Mean flow per incoming lane [veh/h/lane] at the stop line that matters to the ego."""
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    params = env.default_params if params is None else params
    steps = int(params.max_steps)
    n = _all_crossings(env, as_dynamic(params), case_keys(seed, episodes), steps,
                       COUNT_ARM[name])
    hours = episodes * steps * float(params.dt) / 3600.0
    return float(np.sum(np.asarray(n))) / (LANES * hours)
