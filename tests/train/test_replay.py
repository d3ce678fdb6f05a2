"""Replay buffer: wrap-around overwrites the oldest entries; sampling stays in the valid part."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl.train.replay import (
    add_batch,
    add_linked,
    add_where,
    init_links,
    init_replay,
    sample,
    sample_sequences,
)


def example():
    return {"obs": jnp.zeros((2,)), "a": jnp.int32(0)}


def batch(start, n):
    v = jnp.arange(start, start + n)
    return {"obs": jnp.stack([v, -v], axis=-1).astype(jnp.float32), "a": v.astype(jnp.int32)}


def test_wrap_around():
    buf = init_replay(example(), 5)
    buf = add_batch(buf, batch(0, 3))
    assert int(buf.size) == 3 and int(buf.ptr) == 3
    buf = add_batch(buf, batch(3, 3))  # 3, 4 then 5 wraps into slot 0
    assert int(buf.size) == 5 and int(buf.ptr) == 1
    assert buf.data["a"].tolist() == [5, 1, 2, 3, 4]
    buf = add_batch(buf, batch(6, 4))  # slots 1..4
    assert buf.data["a"].tolist() == [5, 6, 7, 8, 9]
    assert buf.data["obs"][:, 1].tolist() == [-5, -6, -7, -8, -9]
    assert int(buf.ptr) == 0 and int(buf.size) == 5


def test_sample_only_valid_entries_and_jit():
    buf = add_batch(init_replay(example(), 100), batch(10, 4))
    s = jax.jit(sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 256)
    assert set(s["a"].tolist()) <= {10, 11, 12, 13}
    assert s["obs"].shape == (256, 2)
    assert len(set(s["a"].tolist())) == 4


def test_add_where_packs_the_kept_rows_in_order_and_wraps():
    buf = init_replay(example(), 4)
    buf = add_where(buf, batch(0, 4), jnp.array([True, False, True, False]))
    assert int(buf.size) == 2 and int(buf.ptr) == 2
    assert buf.data["a"].tolist()[:2] == [0, 2]
    buf = add_where(buf, batch(10, 4), jnp.array([True, True, False, True]))  # 10, 11, 13
    assert int(buf.size) == 4 and int(buf.ptr) == 1
    assert buf.data["a"].tolist() == [13, 2, 10, 11]  # 13 wrapped over the oldest (0)
    assert buf.data["obs"][:, 1].tolist() == [-13, -2, -10, -11]
    same = add_where(buf, batch(20, 4), jnp.zeros(4, bool))
    assert same.data["a"].tolist() == [13, 2, 10, 11] and int(same.ptr) == 1


def test_add_where_refuses_a_batch_larger_than_the_buffer():
    import pytest

    with pytest.raises(ValueError, match="capacity"):
        add_where(init_replay(example(), 2), batch(0, 3), jnp.ones(3, bool))


def linked_buffer(capacity, rows):
    """A buffer of `capacity` fed by two streams: `rows` of (value 0, value 1, keep 0, keep 1,
    cut 0, cut 1), value v stored as a = v."""
    buf, links = init_replay(example(), capacity), init_links(capacity, 2)
    for v0, v1, k0, k1, c0, c1 in rows:
        b = {"obs": jnp.zeros((2, 2)), "a": jnp.array([v0, v1], jnp.int32)}
        buf, links = add_linked(buf, links, b, jnp.array([k0, k1]), jnp.array([c0, c1]))
    return buf, links


def chains(buf, links, length):
    """The chain of up to `length` entries from each position, followed through the links,
    as lists of the entries' values."""
    out = []
    for i in range(int(buf.size)):
        idx = [i]
        for _ in range(length - 1):
            n = int(links.next[idx[-1]])
            if n < 0 or int(links.stamp[n]) != int(links.next_stamp[idx[-1]]):
                break
            idx.append(n)
        out.append([int(buf.data["a"][j]) for j in idx])
    return out


def test_add_linked_chains_each_stream_in_order_and_cuts_at_episode_ends():
    # Stream 0 writes 1, 2, 3 (cut after 2); stream 1 writes 10, then 11 a step later.
    buf, links = linked_buffer(16, [(1, 10, 1, 1, 0, 0), (2, 0, 1, 0, 1, 0),
                                    (3, 11, 1, 1, 0, 0)])
    assert buf.data["a"][:5].tolist() == [1, 10, 2, 3, 11]
    assert chains(buf, links, 3) == [[1, 2], [10, 11], [2], [3], [11]]


def test_a_stream_whose_last_entry_was_overwritten_starts_a_new_chain():
    # Capacity 3: stream 0 writes 1; stream 1's 10, 11, 12 overwrite it; then stream 0's 2
    # must not become the successor of the entry now in 1's place (12).
    buf, links = linked_buffer(3, [(1, 0, 1, 0, 0, 0), (0, 10, 0, 1, 0, 0), (0, 11, 0, 1, 0, 0),
                                   (0, 12, 0, 1, 0, 0), (2, 0, 1, 0, 0, 0)])
    assert buf.data["a"].tolist() == [12, 2, 11]
    assert chains(buf, links, 3) == [[12], [2], [11, 12]]


def test_sample_sequences_draws_runs_and_marks_their_valid_part():
    rows = [(v, 100 + v, 1, 1, int(v == 3), 0) for v in range(6)]  # stream 0 cut after 3
    buf, links = linked_buffer(64, rows)
    data, valid = sample_sequences(buf, links, jax.random.PRNGKey(1), 200, 3)
    a, valid = np.asarray(data["a"]), np.asarray(valid)
    assert a.shape == valid.shape == (200, 3) and valid[:, 0].all()
    for run, ok in zip(a, valid, strict=True):
        n = int(ok.sum())
        assert ok.tolist() == [True] * n + [False] * (3 - n)  # valid, then the masked tail
        assert np.diff(run[:n]).tolist() == [1] * (n - 1)  # consecutive entries of a stream
        assert (run[n:] == run[n - 1]).all()  # the tail repeats the last valid entry
        if run[0] < 100:
            assert n == min(3, (4 if run[0] <= 3 else 6) - run[0])  # cut after 3

