"""The PPO peer learner (`train.ppo`, run by `train.peer`): its config refuses bad values by
name and round-trips through a checkpoint header; a tiny run trains every seed through the
gymnax adapter, ships each seed's actor as rejax computes it, and is evaluated and loaded like
any run folder."""

from __future__ import annotations

import json
import math
import re

import jax
import numpy as np
import pytest

from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.ppo import PPOPolicy

pytest.importorskip("rejax")

from hybridhrl.train import peer, ppo  # noqa: E402


@pytest.mark.parametrize(("field", "value", "words"), [
    ("scenario", "right_turn", "PPOConfig.scenario"),
    ("num_seeds", 0, "PPOConfig.num_seeds = 0 must be an integer >= 1"),
    ("num_envs", 2.5, "PPOConfig.num_envs"),
    ("num_minibatches", 3, "num_minibatches = 3 must divide"),
    ("total_steps", 1000, "PPOConfig.total_steps = 1000 must be a multiple"),
    ("learning_rate", -1.0, "PPOConfig.learning_rate"),
    ("gamma", math.nan, "PPOConfig.gamma"),
    ("activation", "gelu", "PPOConfig.activation"),
    ("hidden", (), "PPOConfig.hidden"),
])
def test_a_bad_config_value_is_refused_by_name(field, value, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        ppo.PPOConfig(**{"scenario": "left_turn", field: value})


def test_presets_budgets_and_the_header_round_trip():
    paper = peer.preset_config("ppo", "paper", "go_straight", num_seeds=5)
    assert isinstance(paper, ppo.PPOConfig)
    assert paper.total_steps == 20 * 2**20 and paper.num_seeds == 5
    assert paper.env_overrides == {"forced_brake_is_collision": True}  # the training world
    assert paper.total_steps // paper.iteration_steps // peer.iterations_per_report(paper) == 20
    d = paper.to_dict()
    assert d["agent"] == "ppo" and d["max_grad_norm"] is None  # JSON has no infinity
    assert peer.config_from_dict(json.loads(json.dumps(d))) == paper
    with pytest.raises(ValueError, match="unknown field 'dropout'"):
        peer.config_from_dict({**d, "dropout": 0.1})
    with pytest.raises(ValueError, match="preset"):
        peer.preset_config("ppo", "huge", "left_turn")
    with pytest.raises(ValueError, match="not a peer learner"):
        peer.preset_config("sac", "paper", "left_turn")


def test_a_tiny_run_ships_what_rejax_trained_and_loads_as_a_policy(tmp_path):
    """2 seeds of 2^15 steps (the smoke preset's program: one compile of about 40 s)."""
    from hybridhrl.evaluate.policies import load_policy
    from hybridhrl.train.config import check_checkpoint_config

    config = peer.preset_config("ppo", "smoke", "left_turn", num_seeds=2)
    lines = []
    summary = peer.run_peer(config, tmp_path, seed=3, test_cases=4, log=lines.append)
    assert len(lines) == 16 and "32,768 of 32,768" in lines[-1]  # once per point, not per seed
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["finished"] and doc["env_steps_per_seed"] == config.total_steps
    assert len(doc["final_eval"]["success"]["per_seed"]) == 2
    for s in (0, 1):
        ev = json.loads((tmp_path / f"eval_seed{s}.json").read_text())
        assert ev["episodes"] == 4 and ev["train_seed"] == s and "comfortable" in ev["metrics"]
    head = ckpt.read_header(tmp_path / "policy.ckpt")
    check_checkpoint_config(tmp_path / "policy.ckpt", head["config"])
    # The shipped actor computes rejax's logits: seed 1 of the checkpoint against rejax's
    # own actor network applied to seed 1's parameters.
    from hybridhrl.env.levels import clip_observation

    ts = summary["state"]
    policy = load_policy(str(tmp_path), "left_turn", train_seed=1)
    assert isinstance(policy, PPOPolicy)
    obs = clip_observation(ts.last_obs[1])  # (envs, 24)
    params = jax.tree_util.tree_map(lambda x: x[1], ts.actor_ts.params)
    algo = ppo.make_algo(config)
    logits = algo.actor.apply(params, obs, method=lambda m, o: m.action_logits(m.features(o)))
    np.testing.assert_allclose(jax.vmap(policy.actor)(obs), logits, rtol=1e-5, atol=1e-5)
    bad = {**head["config"], "future_option": 1}
    ckpt.save(tmp_path / "bad.ckpt", policy.actor, {**head, "config": bad})
    with pytest.raises(ckpt.CheckpointError, match="future_option"):
        check_checkpoint_config(tmp_path / "bad.ckpt", bad)
