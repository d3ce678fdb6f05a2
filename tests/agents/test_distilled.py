"""The distilled planner's policy: GO while the predicted risk is at most tau, re-decided at
every decision (a GO may be given up), the look-ahead's lower level below it; its checkpoint
shapes and loading."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.distilled import (
    DistilledNets,
    DistilledPolicy,
    policy_like,
    policy_of,
)
from hybridhrl.agents.ppo import actor_like
from hybridhrl.env.observation import observation_size


def constant_actor(logit: float, mode: str = "conflict_time"):
    """A network whose output is `logit` for every observation."""
    a = actor_like(observation_size(mode), (4,), "relu", num_actions=1)
    return dataclasses.replace(a, biases=(a.biases[0], jnp.full((1,), logit)))


def plan_of(logit: float, tau: float, committed: bool) -> bool:
    policy = DistilledPolicy(actor=constant_actor(logit), tau=jnp.float32(tau))
    state = dataclasses.replace(policy.init(None, None, None, None),
                                committed=jnp.array(committed))
    obs = jnp.zeros(observation_size("conflict_time"))
    new = policy.plan(None, state, obs, None, None)
    assert bool(new.changing) == bool(new.committed)
    return bool(new.committed)


@pytest.mark.parametrize("committed", [False, True])
def test_go_while_the_predicted_risk_is_at_most_tau_and_a_go_can_be_given_up(committed):
    # logit 0: risk 0.5. GO at tau 0.5 (at most) and above, WAIT below, whatever the state
    # held before: no commit.
    assert plan_of(0.0, 0.5, committed)
    assert plan_of(0.0, 0.6, committed)
    assert not plan_of(0.0, 0.4, committed)
    assert not plan_of(np.log(0.3 / 0.7) + 1e-3, 0.3, committed)  # risk just above 0.3


def test_it_plans_every_half_second_like_the_lookahead():
    from hybridhrl.agents.base import plans

    policy = DistilledPolicy(actor=constant_actor(0.0), tau=jnp.float32(0.5))
    assert plans(policy) and policy.decision_every == 5


def seeds_nets(config, seeds=2):
    like = policy_like(config)
    leaves, tree = jax.tree_util.tree_flatten(like)
    keys = jax.random.split(jax.random.PRNGKey(0), len(leaves))
    return jax.tree_util.tree_unflatten(
        tree, [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves, strict=True)])


CONFIG = {"agent": "distill", "scenario": "left_turn", "num_seeds": 2,
          "observation": "conflict_time",
          "network": {"hidden": [8, 8], "activation": "relu", "layer_norm": False}}


def test_a_checkpoint_loads_each_seeds_network_and_threshold(tmp_path):
    nets = seeds_nets(CONFIG)
    assert isinstance(nets, DistilledNets) and nets.tau.shape == (2,)
    assert nets.actor.kernels[0].shape == (2, observation_size("conflict_time"), 8)
    assert nets.actor.kernels[-1].shape == (2, 8, 1)
    ckpt.save(tmp_path / "policy.ckpt", nets, {"kind": "policy", "config": CONFIG,
                                               "scenario": "left_turn"})
    policy, _ = ckpt.load_policy_checkpoint(tmp_path / "policy.ckpt", seed=1)
    assert isinstance(policy, DistilledPolicy) and policy.observation == "conflict_time"
    assert float(policy.tau) == float(nets.tau[1])
    obs = jnp.linspace(-1, 1, observation_size("conflict_time"))
    want = policy_of(CONFIG, ckpt.seed_slice(nets, 1, 2)).risk(obs)
    assert float(policy.risk(obs)) == float(want)
    with pytest.raises(ValueError, match="ensemble"):
        ckpt.load_policy_checkpoint(tmp_path / "policy.ckpt", ensemble=True)
    with pytest.raises(ValueError, match="out of range"):
        ckpt.load_policy_checkpoint(tmp_path / "policy.ckpt", seed=2)


def test_go_straight_has_no_distilled_planner(tmp_path):
    bad = {**CONFIG, "scenario": "go_straight"}
    with pytest.raises(ValueError, match="left turn only"):
        policy_like(bad)
    ckpt.save(tmp_path / "gs.ckpt", seeds_nets(CONFIG), {"kind": "policy", "config": bad,
                                                         "scenario": "go_straight"})
    with pytest.raises(ckpt.CheckpointError, match="left turn only"):
        ckpt.load_policy_checkpoint(tmp_path / "gs.ckpt")
