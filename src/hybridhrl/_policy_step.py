"""How every rollout steps a policy (`agents.base.Policy`), planning or not.

Here, below every layer, so that the env's renderer, the evaluation rollout and SUMO's loop
share it; `hybridhrl.agents.base` re-exports it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

PLAN_SALT = 0x504C  # fold_in salt of a planning policy's key, apart from `act`'s own draws


def plans(policy) -> bool:
    """Whether `policy` is a planning policy: one with a `plan` method and a static
    `decision_every` (steps between plans), e.g. `agents.lookahead.LookaheadPlanner`."""
    return hasattr(policy, "plan") and hasattr(policy, "decision_every")


def policy_step(policy, t, key, policy_state, obs, env_state, env_params):
    """One step of `policy` at step `t` of its episode: `act`, after `plan` when `policy`
    plans (`plans`) and `t` is a multiple of its `decision_every`.

    `plan(key, policy_state, obs, env_state, env_params) -> policy_state` does the costly
    thinking (sampling futures); `act` then only reads the plan. Pass `t` unbatched (a scan
    counter or a Python int): under `vmap` the plan then stays a real conditional and runs
    once per decision, not at every step. Policies that do not plan see exactly
    `policy.act(key, ...)`; a planning policy's plan draws from `fold_in(key, PLAN_SALT)`.
    """
    if plans(policy):
        k_plan = jax.random.fold_in(key, PLAN_SALT)
        due = jnp.asarray(t) % policy.decision_every == 0
        policy_state = jax.lax.cond(
            due, lambda s: policy.plan(k_plan, s, obs, env_state, env_params), lambda s: s,
            policy_state)
    return policy.act(key, policy_state, obs, env_state, env_params)
