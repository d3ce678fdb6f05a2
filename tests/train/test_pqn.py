"""The PQN peer learner (`train.pqn`, run by `train.peer`): its config refuses bad values by
name and round-trips through a checkpoint header; a tiny run ships each seed's Q-network as
rejax computes it (LayerNorm included), evaluated and loaded like any run folder."""

from __future__ import annotations

import json
import re

import jax
import numpy as np
import pytest

from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.ppo import PPOPolicy

pytest.importorskip("rejax")

from hybridhrl.train import peer, pqn  # noqa: E402


@pytest.mark.parametrize(("field", "value", "words"), [
    ("num_envs", 0, "PQNConfig.num_envs = 0 must be an integer >= 1"),
    ("num_minibatches", 3, "num_minibatches = 3 must divide"),
    ("td_lambda", 1.5, "PQNConfig.td_lambda = 1.5 must be <= 1"),
    ("eps_end", -0.1, "PQNConfig.eps_end"),
    ("gamma", float("inf"), "PQNConfig.gamma"),
    ("observation", "full", "PQNConfig.observation = 'full' is not allowed"),
])
def test_a_bad_config_value_is_refused_by_name(field, value, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        pqn.PQNConfig(**{"scenario": "left_turn", field: value})


def test_the_header_round_trips_and_fixes_the_network():
    paper = peer.preset_config("pqn", "paper", "left_turn", num_seeds=3)
    d = paper.to_dict()
    assert d["agent"] == "pqn" and d["network"] == {"hidden": [64, 64], "activation": "relu",
                                                    "layer_norm": True}
    assert peer.config_from_dict(json.loads(json.dumps(d))) == paper
    with pytest.raises(ValueError, match="network.layer_norm must be True"):
        peer.config_from_dict({**d, "network": {**d["network"], "layer_norm": False}})
    with pytest.raises(ValueError, match=re.escape("network.hidden must be [64, 64]")):
        peer.config_from_dict({**d, "network": {**d["network"], "hidden": [32]}})
    with pytest.raises(ValueError, match="unknown field 'clip_eps'"):
        peer.config_from_dict({**d, "clip_eps": 0.2})  # a PPO field


def test_a_tiny_run_ships_what_rejax_trained_and_loads_as_a_policy(tmp_path):
    """2 seeds of 2^15 steps (the smoke preset's program), with the `conflict_time`
    observation (33 features: the network, the checkpoint and the harness follow it)."""
    import dataclasses

    from hybridhrl.env.levels import clip_observation
    from hybridhrl.evaluate.policies import load_policy
    from hybridhrl.train.config import check_checkpoint_config

    config = dataclasses.replace(peer.preset_config("pqn", "smoke", "go_straight", num_seeds=2),
                                 observation="conflict_time")
    summary = peer.run_peer(config, tmp_path, seed=5, test_cases=4, log=lambda *_: None)
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["finished"] and doc["env_steps_per_seed"] == config.total_steps
    assert len(doc["final_eval"]["success"]["per_seed"]) == 2
    head = ckpt.read_header(tmp_path / "policy.ckpt")
    assert head["agent"] == "pqn"
    check_checkpoint_config(tmp_path / "policy.ckpt", head["config"])
    ts = summary["state"]
    policy = load_policy(str(tmp_path), "go_straight", train_seed=1)
    assert isinstance(policy, PPOPolicy) and policy.name == "pqn"
    assert policy.observation == "conflict_time" and policy.actor.kernels[0].shape == (33, 64)
    obs = clip_observation(ts.last_obs[1])  # (envs, 33)
    params = jax.tree_util.tree_map(lambda x: x[1], ts.q_ts.params)
    q = pqn.make_algo(config).agent.apply(params, obs)
    np.testing.assert_allclose(jax.vmap(policy.actor)(obs), q, rtol=1e-4, atol=1e-4)
