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


def _take_rows(tree, rows):
    """Rows `rows` of every leaf (None = all rows)."""
    return tree if rows is None else jax.tree_util.tree_map(lambda x: x[rows], tree)


def reset_where_done(reset_fn, done, keys_reset, current, max_resets: int):
    """Replace the rows of `current` where `done` by fresh resets, computing few resets.

    Args:
      reset_fn: (keys (R, 2), rows (R,) int or None for all) -> pytree like `current` with R
        rows; it resets the envs `rows` with `keys`.
      done: (B,) bool.
      keys_reset: (B, 2) the reset key of each env.
      current: pytree with leading axis B (e.g. (obs, state)).
      max_resets: size R of the compacted reset batch. When more envs are done, every env is
        reset and selected (so results never depend on R).

    The output equals `where(done, reset_fn(keys_reset, None), current)` row by row. The choice
    is a `lax.cond` on the number of done envs: under an outer `jax.vmap` it becomes a select
    that runs both branches.
    """
    batch = done.shape[0]
    k = int(min(max(max_resets, 1), batch))

    def reset_all(_):
        return _select(done, reset_fn(keys_reset, None), current)

    def reset_few(_):
        # Indices of (up to k) done envs; padding repeats env 0, which is then written with
        # its own value (its reset if it ended, its current value if not).
        rows = jnp.nonzero(done, size=k, fill_value=0)[0]
        fresh = reset_fn(keys_reset[rows], rows)
        d = done[rows]

        def scatter(new, old):
            return old.at[rows].set(_select(d, new, old[rows]))

        return jax.tree_util.tree_map(scatter, fresh, current)

    if k >= batch:  # nothing to save (e.g. batch 1): a plain select, no cond
        return reset_all(None)
    return jax.lax.cond(jnp.sum(done) <= k, reset_few, reset_all, None)


class AutoReset:
    """Resets an episode inside `step` when it ends, so that `lax.scan` can run forever.

    The returned obs/state are those of the new episode where it ended; the last observation of
    the finished episode is in `info.final_obs`. `reward`, `terminated`, `truncated` and the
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
        info = info.replace(final_obs=obs)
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
        obs_out, state_out = reset_where_done(
            lambda keys, rows: v_reset(keys, _take_rows(params, rows) if params_batched
                                       else params),
            done, keys_reset, (obs, state_next), k)
        info = info.replace(final_obs=obs)
        return obs_out, state_out, reward, terminated, truncated, info
