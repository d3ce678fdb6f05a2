"""The distilled planner's training (`train.distill`): the config refused by field, the header
round trip, the soft-label fit, and a tiny run through the command line that ships a policy
the harness loads and scores as the run did."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.train import distill
from hybridhrl.train.distill import DistillConfig


@pytest.mark.parametrize("field, value, words", [
    ("scenario", "go_straight", "left turn only"),
    ("observation", "eyes", "DistillConfig.observation = 'eyes'"),
    ("rounds", 0, "DistillConfig.rounds = 0 must be an integer >= 1"),
    ("futures", 2.5, "DistillConfig.futures = 2.5"),
    ("dagger_max", True, "DistillConfig.dagger_max = True"),
    ("horizon", 0.0, "DistillConfig.horizon = 0.0 must be a number"),
    ("learning_rate", float("nan"), "DistillConfig.learning_rate = nan"),
    ("hidden", [], "DistillConfig.hidden = [] must be a non-empty list"),
    ("hidden", [8, 0], "DistillConfig.hidden = [8, 0]"),
    ("taus", [0.1, 1.5], "DistillConfig.taus = [0.1, 1.5] must be a non-empty list of numbers"),
    ("taus", "0.3", "DistillConfig.taus = '0.3'"),
])
def test_a_bad_config_value_is_refused_by_name(field, value, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        DistillConfig(**{field: value})


def test_presets_and_the_header_round_trip():
    for name in distill.PRESETS:
        c = distill.preset_config(name, num_seeds=3)
        assert distill.config_from_dict(json.loads(json.dumps(c.to_dict()))) == c
    head = DistillConfig().to_dict()
    assert head["agent"] == "distill" and head["network"]["hidden"] == [128, 128]
    assert distill.preset_config("paper") == DistillConfig()  # the measured configuration
    for bad, words in (({**head, "future_option": 1}, "unknown field 'future_option'"),
                       ({**head, "network": {"dropout": 0.1}}, "unknown field 'network.dropout'"),
                       ({**head, "agent": "ppo"}, "agent must be 'distill'")):
        with pytest.raises(ValueError, match=words):
            distill.config_from_dict(bad)
    with pytest.raises(ValueError, match="preset = 'huge'"):
        distill.preset_config("huge")


def test_the_fit_learns_a_risk_from_soft_labels():
    config = DistillConfig(hidden=(16,), observation="paper")
    key_x, key_init, key_fit = jax.random.split(jax.random.PRNGKey(0), 3)
    X = jax.random.normal(key_x, (512, 24))
    y = jnp.where(X[:, 0] > 0, 0.9, 0.1)  # a soft label: the risk depends on one feature
    actor = distill.new_actor(config, key_init)
    before = np.asarray(jax.nn.sigmoid(jax.vmap(actor)(X)[:, 0]))
    actor, loss = distill.fit(actor, X, y, key_fit, 300, 64, 1e-2)
    pred = np.asarray(jax.nn.sigmoid(jax.vmap(actor)(X)[:, 0]))
    assert np.abs(pred - y).mean() < 0.1 < np.abs(before - y).mean()
    entropy = -np.mean(y * np.log(y) + (1 - y) * np.log(1 - y))  # the loss's floor
    assert entropy <= float(loss) < entropy + 0.1


def test_a_tiny_run_through_the_command_line_ships_a_policy_that_scores_as_the_run(tmp_path,
                                                                                   capsys):
    """The smoke preset (4 teacher cases, 2 rounds, 2 futures of 3 s): one compile of each
    program, about a minute."""
    from hybridhrl import cli
    from hybridhrl.agents import checkpoint as ckpt
    from hybridhrl.agents.distilled import DistilledPolicy
    from hybridhrl.evaluate.harness import evaluate_policy
    from hybridhrl.evaluate.policies import load_policy
    from hybridhrl.train.config import check_checkpoint_config

    out = tmp_path / "run"
    assert cli.main(["train", "--agent", "distill", "--preset", "smoke", "--out", str(out),
                     "--seed", "5", "--set", "tune_episodes=4"]) == 0
    printed = capsys.readouterr().out
    assert "teacher on 4 training cases" in printed and "round 2:" in printed
    assert "trained distill on left_turn: 1 seed(s)" in printed and "safe success" in printed
    summary = json.loads((out / "summary.json").read_text())
    rounds = summary["seeds"][0]["rounds"]
    assert [r["round"] for r in rounds] == [1, 2]
    assert 0 < rounds[0]["labels"] < rounds[1]["labels"] <= rounds[0]["labels"] + 64
    assert summary["seeds"][0]["tau"] in (0.2, 0.6)
    head = ckpt.read_header(out / "policy.ckpt")
    check_checkpoint_config(out / "policy.ckpt", head["config"])
    policy = load_policy(str(out / "policy.ckpt"), "left_turn")
    assert isinstance(policy, DistilledPolicy)
    assert float(policy.tau) == np.float32(summary["seeds"][0]["tau"])
    doc = json.loads((out / "eval.json").read_text())
    assert doc["episodes"] == 500 and doc["train_seed"] == 0
    again = evaluate_policy("left_turn", policy, episodes=500, chunk=250)
    assert again["metrics"] == doc["metrics"]  # the loaded policy is the one the run scored
