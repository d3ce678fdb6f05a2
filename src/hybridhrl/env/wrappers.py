"""Wrappers over the functional env: auto-reset."""

from __future__ import annotations

import jax
import jax.numpy as jnp


class AutoReset:
    """Resets an episode inside `step` when it ends, so that `lax.scan` can run forever.

    The returned obs/state are those of the new episode where it ended; the last observation of
    the finished episode is in `info["final_obs"]`. `reward`, `terminated`, `truncated` and the
    event flags refer to the step that ended it.
    """

    def __init__(self, env):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    def __hash__(self):
        return hash(("AutoReset", self.env))

    def __eq__(self, other):
        return isinstance(other, AutoReset) and other.env == self.env

    def reset(self, key, params):
        return self.env.reset(key, params)

    def step(self, key, state, action, params):
        key_step, key_reset = jax.random.split(key)
        obs, state_next, reward, terminated, truncated, info = self.env.step(
            key_step, state, action, params
        )
        obs_reset, state_reset = self.env.reset(key_reset, params)
        done = terminated | truncated
        state_out = jax.tree_util.tree_map(
            lambda r, s: jnp.where(done, r, s), state_reset, state_next
        )
        obs_out = jnp.where(done, obs_reset, obs)
        info = {**info, "final_obs": obs}
        return obs_out, state_out, reward, terminated, truncated, info
