"""The PPO peer learner's policy: the actor's arithmetic, the greedy option driven by the
behavior level's controller, and its checkpoint (every seed, no ensemble) loading without
rejax."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents import ppo
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.levels import OBS_BOUND, ActionLevel
from hybridhrl.env.params import default_params

CONFIG = {"agent": "ppo", "scenario": "left_turn", "observation": "paper",
          "action_level": "behavior", "num_seeds": 2,
          "network": {"hidden": [5, 3], "activation": "tanh"}}


def _actor(key, seeds=None, like=None):
    like = ppo.actor_like(24, (5, 3), "tanh") if like is None else like
    leaves, tree = jax.tree_util.tree_flatten(like)
    keys = jax.random.split(key, len(leaves))
    shape = (lambda x: x.shape) if seeds is None else (lambda x: (seeds, *x.shape))
    return jax.tree_util.tree_unflatten(
        tree, [jax.random.normal(k, shape(x)) for k, x in zip(keys, leaves, strict=True)])


def test_the_actor_is_dense_layers_with_the_activation_between():
    actor = _actor(jax.random.PRNGKey(0))
    obs = np.random.default_rng(0).normal(size=24).astype(np.float32)
    w, b = [np.asarray(x) for x in actor.kernels], [np.asarray(x) for x in actor.biases]
    want = np.tanh(np.tanh(obs @ w[0] + b[0]) @ w[1] + b[1]) @ w[2] + b[2]
    np.testing.assert_allclose(actor(jnp.asarray(obs)), want, rtol=1e-5, atol=1e-5)
    assert [k.shape for k in actor.kernels] == [(24, 5), (5, 3), (3, 2)]
    with pytest.raises(ValueError, match="activation"):
        ppo.actor_like(24, (4,), "gelu")


def test_a_layer_norm_actor_normalizes_each_hidden_layer_before_its_activation():
    """PQN's network (train.pqn): Dense, LayerNorm (flax's: biased variance, eps 1e-6), ReLU."""
    like = ppo.actor_like(24, (5, 3), "relu", layer_norm=True)
    assert [(s.shape, b.shape) for s, b in like.norms] == [((5,), (5,)), ((3,), (3,))]
    actor = _actor(jax.random.PRNGKey(4), like=like)
    obs = np.random.default_rng(1).normal(size=24).astype(np.float32)
    w, b = [np.asarray(x) for x in actor.kernels], [np.asarray(x) for x in actor.biases]
    norms = [[np.asarray(x) for x in pair] for pair in actor.norms]

    def norm(x, scale, bias):
        return (x - x.mean()) / np.sqrt(x.var() + 1e-6) * scale + bias

    h = obs
    for i in range(2):
        h = np.maximum(norm(h @ w[i] + b[i], *norms[i]), 0.0)
    np.testing.assert_allclose(actor(jnp.asarray(obs)), h @ w[2] + b[2], rtol=1e-4, atol=1e-4)
    config = {**CONFIG, "agent": "pqn",
              "network": {"hidden": [5, 3], "activation": "relu", "layer_norm": True}}
    assert jax.tree_util.tree_structure(ppo.policy_like(config)) == \
        jax.tree_util.tree_structure(jax.tree_util.tree_map(lambda x: x[None], like))
    assert ppo.policy_of(config, actor).name == "pqn"


def test_the_policy_drives_the_most_likely_option_with_its_controller():
    env = IntersectionEnv("left_turn")
    params = default_params("left_turn")
    obs, state = env.reset(jax.random.PRNGKey(3), params)
    level = ActionLevel("left_turn", "behavior")
    for option in (0, 1):  # an actor whose logits favour `option` whatever it sees
        actor = ppo.actor_like(24, (4,), "relu")
        bias = jnp.zeros(2).at[option].set(1.0)
        actor = ppo.PPOActor(kernels=actor.kernels, biases=(actor.biases[0], bias),
                             activation="relu")
        policy = ppo.policy_of(CONFIG, actor)
        out, pstate = policy.act(None, policy.init(None, obs, state, params), obs, state,
                                 params)
        action, want = level.decode(option, state, params)
        assert int(out.option) == option == int(want) and pstate == ()
        np.testing.assert_array_equal(out.action, action)
    # It reads the adapters' clipped observation: a huge entry acts as OBS_BOUND.
    actor = _actor(jax.random.PRNGKey(1))
    policy = ppo.policy_of(CONFIG, actor)
    big = obs.at[0].set(1e6)
    clipped = obs.at[0].set(OBS_BOUND)
    a = policy.act(None, (), big, state, params)[0]
    b = policy.act(None, (), clipped, state, params)[0]
    assert int(a.option) == int(b.option) == int(jnp.argmax(actor(clipped)))


def test_a_ppo_checkpoint_loads_every_seed_and_refuses_an_ensemble(tmp_path):
    actors = _actor(jax.random.PRNGKey(2), seeds=2)
    path = tmp_path / "policy.ckpt"
    ckpt.save(path, actors, {"kind": "policy", "config": CONFIG, "scenario": "left_turn"})
    obs = jnp.linspace(-1.0, 1.0, 24)
    for seed in (0, 1):
        policy, header = ckpt.load_policy_checkpoint(path, seed=seed)
        assert isinstance(policy, ppo.PPOPolicy) and header["config"] == CONFIG
        mine = ckpt.seed_slice(actors, seed, seed + 1)
        np.testing.assert_array_equal(policy.actor(obs), mine(obs))
    with pytest.raises(ValueError, match="train_seed = 2 is out of range"):
        ckpt.load_policy_checkpoint(path, seed=2)
    with pytest.raises(ValueError, match="ensemble"):
        ckpt.load_policy_checkpoint(path, ensemble=True)
    bad = {**CONFIG, "network": {"hidden": [5, 3]}}  # no activation
    ckpt.save(path, actors, {"kind": "policy", "config": bad, "scenario": "left_turn"})
    with pytest.raises(ckpt.CheckpointError, match="cannot read"):
        ckpt.load_policy_checkpoint(path)
