"""Replay buffer: wrap-around overwrites the oldest entries; sampling stays in the valid part."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hybridhrl.train.replay import add_batch, add_where, init_replay, sample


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
