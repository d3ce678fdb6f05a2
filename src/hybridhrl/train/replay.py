"""Device-resident uniform replay buffer as a pytree (fixed capacity, wrap-around).

The buffer holds a pytree of arrays with leading axis `capacity`, an insertion pointer and the
number of valid entries. `add_batch` writes B transitions at `ptr, ptr+1, ...` modulo the
capacity (the oldest are overwritten); `add_where` writes only the rows a mask keeps, packed in
the same order; `sample` draws uniformly among the valid ones. With `Links` beside it, the
entries of several streams (environments) are chained in order (`add_linked`) and drawn as
runs of consecutive entries (`sample_sequences`), for multi-step returns.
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


class Links(eqx.Module):
    """Successor links between a replay's entries: the entries of B streams (environments),
    added with `add_linked`, chain each entry to the next one of its stream until a cut (an
    episode's end), so that `sample_sequences` can draw runs of consecutive entries. Every
    entry carries its write number; a link remembers its successor's, so a link to an
    overwritten entry is seen as cut."""

    stamp: jnp.ndarray  # (capacity,) int32 write number of the entry held at each position
    next: jnp.ndarray  # (capacity,) int32 position of the entry's successor, -1 none (yet)
    next_stamp: jnp.ndarray  # (capacity,) int32 the successor's write number, -1 none
    last: jnp.ndarray  # (B,) int32 position of each stream's latest entry, -1 after a cut
    last_stamp: jnp.ndarray  # (B,) int32 its write number
    count: jnp.ndarray  # int32 entries written so far


def init_links(capacity: int, streams: int) -> Links:
    """No entries, no links, for a replay of `capacity` fed by `streams` streams."""
    none = jnp.full((capacity,), -1, jnp.int32)
    return Links(stamp=none, next=none, next_stamp=none,
                 last=jnp.full((streams,), -1, jnp.int32),
                 last_stamp=jnp.full((streams,), -1, jnp.int32), count=jnp.int32(0))


def add_linked(buf: Replay, links: Links, batch: dict, keep, cut) -> tuple[Replay, Links]:
    """`add_where` of the rows `keep` (B,) of one row per stream, each kept row linked as the
    successor of its stream's previous entry; a kept row with `cut` (B,) ends its stream's
    chain (the stream's next entry starts a new one)."""
    cap = buf.capacity
    keep = jnp.asarray(keep, bool)
    rank = jnp.cumsum(keep.astype(jnp.int32)) - 1
    pos = (buf.ptr + rank) % cap
    stamp = links.count + rank
    at = jnp.where(keep, pos, cap)  # cap: out of bounds, dropped
    own = links.stamp.at[at].set(stamp, mode="drop")
    nxt = links.next.at[at].set(-1, mode="drop")
    nxt_stamp = links.next_stamp.at[at].set(-1, mode="drop")
    prev = jnp.maximum(links.last, 0)
    linked = keep & (links.last >= 0) & (own[prev] == links.last_stamp)  # not overwritten
    at_prev = jnp.where(linked, prev, cap)
    links = Links(stamp=own, next=nxt.at[at_prev].set(pos, mode="drop"),
                  next_stamp=nxt_stamp.at[at_prev].set(stamp, mode="drop"),
                  last=jnp.where(keep, jnp.where(jnp.asarray(cut, bool), -1, pos), links.last),
                  last_stamp=jnp.where(keep, stamp, links.last_stamp),
                  count=links.count + keep.sum().astype(jnp.int32))
    return add_where(buf, batch, keep), links


def sample_sequences(buf: Replay, links: Links, key, num: int, length: int):
    """`num` runs of up to `length` consecutive entries of one stream, each starting at an
    entry drawn as `sample` draws: (data with leading axes (num, length), valid (num,
    length) bool). Entry t of a run is valid while the chain from the start continues;
    after a cut the run repeats its last valid entry (masked out by `valid`)."""
    idx = jax.random.randint(key, (num,), 0, jnp.maximum(buf.size, 1))
    cols, valid = [idx], [jnp.ones((num,), bool)]
    for _ in range(length - 1):
        prev, ok = cols[-1], valid[-1]
        nxt = links.next[prev]
        ok = ok & (nxt >= 0) & (links.stamp[jnp.maximum(nxt, 0)] == links.next_stamp[prev])
        cols.append(jnp.where(ok, nxt, prev))
        valid.append(ok)
    idx, valid = jnp.stack(cols, axis=1), jnp.stack(valid, axis=1)
    return jax.tree_util.tree_map(lambda d: d[idx], buf.data), valid

