"""Fully connected Q-networks (Equinox) for the hierarchical and flat agents (paper §III-B).

Every network maps one observation (D,) to Q-values; batch with `jax.vmap`.

  QNetwork(s)             -> (A,)   behavior Q^b over options, flat DDQN over joint actions
  OptionQNetwork(s, b)    -> (A,)   throttle Q^t, steering Q^s, trajectory Q^p; the option b
                                    enters as a one-hot vector concatenated to s
  MeanQ(stacked)(...)     -> (A,)   the mean Q-values of K networks of one kind stacked along
                                    a leading axis (an ensemble of independently trained seeds)
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp


class MLP(eqx.Module):
    """ReLU MLP with hidden widths `hidden` and a linear output layer."""

    layers: tuple

    def __init__(self, in_size: int, out_size: int, hidden: tuple[int, ...], *, key):
        sizes = (in_size, *hidden, out_size)
        keys = jax.random.split(key, len(sizes) - 1)
        self.layers = tuple(eqx.nn.Linear(a, b, key=k)
                            for a, b, k in zip(sizes[:-1], sizes[1:], keys, strict=True))

    def __call__(self, x):
        for layer in self.layers[:-1]:
            x = jax.nn.relu(layer(x))
        return self.layers[-1](x)


class QNetwork(eqx.Module):
    """Q(s) over `num_actions` discrete actions: obs (D,) -> (num_actions,)."""

    mlp: MLP

    def __init__(self, obs_size: int, num_actions: int, hidden: tuple[int, ...], *, key):
        self.mlp = MLP(obs_size, num_actions, hidden, key=key)

    def __call__(self, obs):
        return self.mlp(obs)


class OptionQNetwork(eqx.Module):
    """Q(s, b) over `num_actions`: obs (D,), option int -> (num_actions,); b as a one-hot."""

    mlp: MLP
    num_options: int = eqx.field(static=True)

    def __init__(self, obs_size: int, num_options: int, num_actions: int,
                 hidden: tuple[int, ...], *, key):
        self.num_options = num_options
        self.mlp = MLP(obs_size + num_options, num_actions, hidden, key=key)

    def __call__(self, obs, option):
        onehot = jax.nn.one_hot(option, self.num_options, dtype=obs.dtype)
        return self.mlp(jnp.concatenate([obs, onehot], axis=-1))


class MeanQ(eqx.Module):
    """Ensemble of K Q-networks of one kind: the mean of their Q-values, same call signature.

    `stacked` is a QNetwork or OptionQNetwork whose array leaves carry a leading axis K (as
    the training loop's vmapped seeds do); `MeanQ(stacked)(obs[, option])` -> (A,).
    """

    stacked: eqx.Module

    def __call__(self, *args):
        arrays, static = eqx.partition(self.stacked, eqx.is_array)
        q = jax.vmap(lambda a: eqx.combine(a, static)(*args))(arrays)  # (K, A)
        return q.mean(axis=0)


def bin_values(num_bins: int):
    """`num_bins` control values evenly spaced in [-1, 1], shape (num_bins,)."""
    if num_bins < 2:
        raise ValueError(f"num_bins = {num_bins!r} must be >= 2")
    return jnp.linspace(-1.0, 1.0, num_bins, dtype=jnp.float32)


def nearest_bin(values, x):
    """Index (int32) of the entry of `values` (n,) nearest to the scalar `x`."""
    return jnp.argmin(jnp.abs(values - x)).astype(jnp.int32)
