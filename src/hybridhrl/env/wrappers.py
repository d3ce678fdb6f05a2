"""Wrappers over the functional env: auto-reset."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _select(done, new, old):
    """Per-env choice between two pytrees with a leading batch axis (or none)."""
    def pick(n, o):
        d = jnp.reshape(done, done.shape + (1,) * (o.ndim - done.ndim))
        return jnp.where(d, n, o)

    return jax.tree_util.tree_map(pick, new, old)


class AutoReset:
    """Resets an episode inside `step` when it ends, so that `lax.scan` can run forever.

    The returned obs/state are those of the new episode where it ended; the last observation of
    the finished episode is in `info["final_obs"]`. `reward`, `terminated`, `truncated` and the
    event flags refer to the step that ended it.

    `step` is for one env (batch it with `jax.vmap`); it computes a reset every step and keeps
    it where the episode ended. `step_batch` gives the same results for a batch but resets
    only the envs that ended (see there): use it for large batches.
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
        state_out = _select(done, state_reset, state_next)
        obs_out = jnp.where(done, obs_reset, obs)
        info = {**info, "final_obs": obs}
        return obs_out, state_out, reward, terminated, truncated, info

    def step_batch(self, keys, states, actions, params, *, params_batched: bool = False,
                   max_resets: int | None = None):
        """`jax.vmap(self.step)` over a batch, resetting only the envs whose episode ended.

        Args:
          keys: (B, 2) keys, states: batched EnvState, actions: (B, 2).
          params: EnvParams shared by all envs, or batched on axis 0 with params_batched=True.
          max_resets: size of the compacted reset batch, default max(1, ceil(B / 16)). When
            more envs end in one step, that step resets all B (so results never change).

        The outputs are identical to `jax.vmap(self.step)` with the same keys (each env's reset
        uses the same key either way); only the work differs: a fresh scene costs about a third
        of a step, and a few envs end per step, so resetting a compacted batch of the ended
        ones saves most of it. The choice is a `lax.cond` on the number of ended envs: under
        an outer `jax.vmap` (e.g. over seeds) it turns into a select that runs both branches,
        so batch seeds into B instead, or use `jax.vmap(self.step)`.
        """
        batch = actions.shape[0]
        k = max_resets if max_resets is not None else max(1, -(-batch // 16))
        k = int(min(max(k, 1), batch))
        split = jax.vmap(jax.random.split)(keys)
        keys_step, keys_reset = split[:, 0], split[:, 1]
        p_axis = 0 if params_batched else None
        obs, state_next, reward, terminated, truncated, info = jax.vmap(
            self.env.step, in_axes=(0, 0, 0, p_axis))(keys_step, states, actions, params)
        done = terminated | truncated
        v_reset = jax.vmap(self.env.reset, in_axes=(0, p_axis))

        def reset_all(_):
            obs_r, state_r = v_reset(keys_reset, params)
            return _select(done, obs_r, obs), _select(done, state_r, state_next)

        def reset_few(_):
            # Indices of (up to k) ended envs; padding repeats env 0, which then gets written
            # with its own value (its reset if it ended, its next state if not).
            idx = jnp.nonzero(done, size=k, fill_value=0)[0]
            p_idx = jax.tree_util.tree_map(lambda x: x[idx], params) if params_batched \
                else params
            obs_r, state_r = v_reset(keys_reset[idx], p_idx)
            d = done[idx]

            def scatter(new, old):
                return old.at[idx].set(_select(d, new, old[idx]))

            return (scatter(obs_r, obs),
                    jax.tree_util.tree_map(scatter, state_r, state_next))

        obs_out, state_out = jax.lax.cond(jnp.sum(done) <= k, reset_few, reset_all, None)
        info = {**info, "final_obs": obs}
        return obs_out, state_out, reward, terminated, truncated, info
