"""Device-resident uniform replay buffer as a pytree (fixed capacity, wrap-around).

The buffer holds a pytree of arrays with leading axis `capacity`, an insertion pointer and the
number of valid entries. `add_batch` writes B transitions at `ptr, ptr+1, ...` modulo the
capacity (the oldest are overwritten); `add_where` writes only the rows a mask keeps, packed in
the same order; `sample` draws uniformly among the valid ones.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp


class Replay(eqx.Module):
    data: dict  # field -> (capacity, ...)
    ptr: jnp.ndarray  # int32, next write position
    size: jnp.ndarray  # int32, number of valid entries

    @property
    def capacity(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[0]


def init_replay(example: dict, capacity: int) -> Replay:
    """An empty buffer for transitions shaped like `example` (one transition, no batch axis)."""
    data = jax.tree_util.tree_map(
        lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example)
    return Replay(data=data, ptr=jnp.int32(0), size=jnp.int32(0))


def add_batch(buf: Replay, batch: dict) -> Replay:
    """Append B transitions (leading axis B), overwriting the oldest when full."""
    cap = buf.capacity
    n = jax.tree_util.tree_leaves(batch)[0].shape[0]
    idx = (buf.ptr + jnp.arange(n, dtype=jnp.int32)) % cap
    data = jax.tree_util.tree_map(lambda d, x: d.at[idx].set(x.astype(d.dtype)), buf.data, batch)
    return Replay(data=data, ptr=(buf.ptr + n) % cap, size=jnp.minimum(buf.size + n, cap))


def add_where(buf: Replay, batch: dict, keep) -> Replay:
    """Append the rows of `batch` where `keep` (B,) is True, in order, packed at `ptr, ...`.

    B must not exceed the capacity. Rows not kept are dropped (written nowhere).
    """
    cap = buf.capacity
    n = jax.tree_util.tree_leaves(batch)[0].shape[0]
    if n > cap:
        raise ValueError(f"add_where: batch of {n} rows exceeds the capacity {cap}")
    keep = jnp.asarray(keep, bool)
    rank = jnp.cumsum(keep.astype(jnp.int32)) - 1
    idx = jnp.where(keep, (buf.ptr + rank) % cap, cap)  # cap: out of bounds, dropped
    data = jax.tree_util.tree_map(
        lambda d, x: d.at[idx].set(x.astype(d.dtype), mode="drop"), buf.data, batch)
    kept = keep.sum().astype(jnp.int32)
    return Replay(data=data, ptr=(buf.ptr + kept) % cap, size=jnp.minimum(buf.size + kept, cap))


def sample(buf: Replay, key, batch_size: int) -> dict:
    """`batch_size` transitions drawn uniformly with replacement from the valid entries."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    return jax.tree_util.tree_map(lambda d: d[idx], buf.data)
