"""Q-network shapes, option conditioning and the control bins."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hybridhrl.agents.networks import (
    MLP,
    MeanQ,
    OptionQNetwork,
    QNetwork,
    bin_values,
    nearest_bin,
)


def test_mlp_and_qnetwork_shapes():
    key = jax.random.PRNGKey(0)
    q = QNetwork(24, 2, (16, 8), key=key)
    assert q(jnp.zeros(24)).shape == (2,)
    assert jax.vmap(q)(jnp.zeros((5, 24))).shape == (5, 2)
    mlp = MLP(3, 4, (7,), key=key)
    assert [layer.weight.shape for layer in mlp.layers] == [(7, 3), (4, 7)]


def test_option_network_depends_on_option():
    q = OptionQNetwork(24, 2, 9, (16,), key=jax.random.PRNGKey(1))
    obs = jax.random.normal(jax.random.PRNGKey(2), (24,))
    q0, q1 = q(obs, jnp.int32(0)), q(obs, jnp.int32(1))
    assert q0.shape == (9,)
    assert not jnp.allclose(q0, q1)
    qb = jax.vmap(q)(jnp.stack([obs, obs]), jnp.array([0, 1]))
    assert jnp.allclose(qb[0], q0) and jnp.allclose(qb[1], q1)


def test_mean_q_is_the_mean_of_the_members():
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    members = [OptionQNetwork(24, 2, 9, (16,), key=k) for k in keys]
    stacked = jax.vmap(lambda k: OptionQNetwork(24, 2, 9, (16,), key=k))(keys)
    obs = jax.random.normal(jax.random.PRNGKey(4), (24,))
    want = sum(m(obs, jnp.int32(1)) for m in members) / 3
    assert jnp.allclose(MeanQ(stacked)(obs, jnp.int32(1)), want, atol=1e-6)
    # Batched like any Q-network.
    assert jax.vmap(MeanQ(stacked))(jnp.stack([obs] * 5), jnp.zeros(5, jnp.int32)).shape == (5, 9)


def test_bins():
    v = bin_values(9)
    assert v.shape == (9,) and float(v[0]) == -1.0 and float(v[-1]) == 1.0
    assert float(v[4]) == 0.0
    assert int(nearest_bin(v, 0.3)) == 5  # 0.25
    assert int(nearest_bin(v, -2.0)) == 0
    import pytest

    with pytest.raises(ValueError, match="num_bins"):
        bin_values(1)
