"""The one policy interface every agent implements, learned or scripted.

A policy is an object with two pure methods (jit- and vmap-able over one scene):

    policy_state = policy.init(key, obs, env_state, env_params)
    out, policy_state = policy.act(key, policy_state, obs, env_state, env_params)

`out` is a `PolicyOutput`. Scripted policies may read the privileged `env_state`; learned
policies read only `obs`. `policy_state` is any pytree (an empty tuple when unused), e.g. the
option currently held, or a controller's integrator. A planning policy also has
`plan(key, policy_state, obs, env_state, env_params) -> policy_state` and a static
`decision_every`; every rollout steps a policy through `policy_step`, which plans when due.
"""

from __future__ import annotations

from typing import Any, Protocol

import equinox as eqx
import jax.numpy as jnp

from hybridhrl._policy_step import PLAN_SALT, plans, policy_step  # noqa: F401 (re-exported)

NO_OPTION = -1


class PolicyOutput(eqx.Module):
    """What a policy does in one step (one scene)."""

    action: jnp.ndarray  # (2,) throttle/brake and steering in [-1, 1]
    option: jnp.ndarray  # int32 behavior option (0 conservative, 1 proactive); -1 for flat
    waypoint: jnp.ndarray  # int32 waypoint index of a trajectory layer; -1 when none


def make_output(action, option=NO_OPTION, waypoint=-1) -> PolicyOutput:
    return PolicyOutput(
        action=jnp.asarray(action, jnp.float32),
        option=jnp.asarray(option, jnp.int32),
        waypoint=jnp.asarray(waypoint, jnp.int32),
    )


class Policy(Protocol):
    name: str

    def init(self, key, obs, env_state, env_params) -> Any: ...

    def act(self, key, policy_state, obs, env_state, env_params) -> tuple[PolicyOutput, Any]: ...

