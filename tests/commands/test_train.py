"""`hybridhrl train`: every mistake (options, --set values at any depth, presets, --out,
--resume, --tensorboard) refused in one line before anything is compiled or written; a tiny
run leaves its files."""

from __future__ import annotations

import json
import shutil

import pytest

from hybridhrl.commands import UserError
from hybridhrl.commands import train as train_cmd

from .conftest import expand

S = ["--preset", "smoke"]
P = ["--agent", "ppo", "--preset", "smoke"]
D = ["--agent", "distill", "--preset", "smoke"]
MISTAKES = [
    # options
    (["--agent", "sac"], "unknown agent 'sac'"),
    (["--scenario", "roundabout"], "unknown scenario"),
    (["--seeds", "0"], "--seeds"),
    (["--seeds", "two"], "not an integer"),
    (["--steps", "x"], "not an integer"),
    (["--steps", "0"], "out of range"),
    (["--seed", "-1"], "--seed"),
    (["--seed", str(2**31)], "out of range"),
    (["--reading", "nope"], "unknown reading 'nope'"),
    (["--no-eval=1"], "ignored explicit argument"),
    # presets
    (["--preset", "enormous"], "preset = 'enormous' is not allowed"),
    (["--preset", "missing.json"], "does not exist"),
    (["--preset", "{bad_json}"], "is not valid JSON"),
    (["--preset", "{list_json}"], "holds a JSON list"),
    (["--preset", "{dir_json}"], "cannot be read"),
    (["--preset", "{bad_block_json}"], "per_scenario must map names to objects"),
    # --set: syntax and conflicts
    (S + ["--set", "num_envs"], "must look like FIELD=VALUE"),
    (S + ["--set", "=5"], "must look like FIELD=VALUE"),
    (S + ["--set", "network..hidden=1"], "has an empty part"),
    (S + ["--set", "network=5", "--set", "network.hidden=[8]"], "conflicts with --set network=5"),
    (S + ["--set", "network.hidden=[8]", "--set", "network=5"], "conflicts with the --set"),
    (S + ["--set", "scenario=go_straight"], "use --scenario instead"),
    (S + ["--set", "agent=ddqn"], "use --agent instead"),
    (S + ["--set", "num_seeds=2", "--seeds", "3"], "both given"),
    (S + ["--set", "total_steps=8", "--steps", "9"], "both given"),
    (S + ["--set", "exploration.reading=paper_text", "--reading", "paper_box"], "both given"),
    # --set: top-level values
    (S + ["--set", "nosuch=1"], "TrainConfig has no field 'nosuch'"),
    (S + ["--set", "hidden=[8]"], "did you mean network.hidden?"),
    (S + ["--set", "num_envs=-1"], "TrainConfig.num_envs = -1 is out of range"),
    (S + ["--set", "num_envs=4.0"], "TrainConfig.num_envs = 4.0 must be an integer"),
    (S + ["--set", "num_envs=true"], "must be an integer"),
    (S + ["--set", "learning_rate=abc"], "TrainConfig.learning_rate = 'abc' must be a number"),
    (S + ["--set", "learning_rate=NaN"], "TrainConfig.learning_rate = nan is out of range"),
    (S + ["--set", "learning_rate=[0.1]"], "TrainConfig.learning_rate"),
    (S + ["--set", "reward_scale=Infinity"], "TrainConfig.reward_scale = inf is out of range"),
    (S + ["--set", "gamma=null"], "TrainConfig.gamma = None must be a number"),
    (S + ["--set", "stopping_rule=1"], "must be true or false"),
    (S + ["--set", "observation=5"], "TrainConfig.observation = 5 is not allowed"),
    (S + ["--set", "eval_seed=abc"], "TrainConfig.eval_seed = 'abc' must be an integer"),
    (S + ["--set", "snapshot_ensemble=2"], "needs select_best = true"),
    (S + ["--set", "ensemble_size=3", "--seeds", "2"], "must divide num_seeds"),
    (S + ["--set", "lr_end_factor=0.5"], "was removed"),
    # --set: nested network
    (S + ["--set", "network=5"], "TrainConfig.network = 5 must be an object of NetworkConfig"),
    (S + ["--set", "network=[8, 8]"], "TrainConfig.network = [8, 8] must be an object"),
    (S + ["--set", "network.hidden=[0]"], "NetworkConfig.hidden = 0 is out of range"),
    (S + ["--set", "network.hidden=5"], "NetworkConfig.hidden = 5 must be a list"),
    (S + ["--set", "network.hidden=[]"], "NetworkConfig.hidden = [] must be a list"),
    (S + ["--set", "network.hidden=abc"], "NetworkConfig.hidden = 'abc' must be a list"),
    (S + ["--set", "network.hidden=[8.5]"], "NetworkConfig.hidden = 8.5 must be an integer"),
    (S + ["--set", "network.hidden=[true]"], "must be an integer"),
    (S + ["--set", "network.hidden=[[8]]"], "must be an integer"),
    (S + ["--set", "network.nosuch=1"], "NetworkConfig has no field 'nosuch'"),
    (S + ["--set", "network.throttle_bins=2.5"], "NetworkConfig.throttle_bins = 2.5 must be"),
    (S + ["--set", "network.steer_bins=1"], "NetworkConfig.steer_bins = 1 is out of range"),
    (S + ["--set", "network.lateral_offsets=[]"], "NetworkConfig.lateral_offsets"),
    (S + ["--set", "network.speed_levels=[\"a\"]"], "NetworkConfig.speed_levels = 'a'"),
    (S + ["--set", "network.lookahead=0"], "NetworkConfig.lookahead = 0 is out of range"),
    # --set: nested exploration
    (S + ["--set", "exploration=3"], "TrainConfig.exploration = 3 must be an object"),
    (S + ["--set", "exploration.eta=1.5"], "ExplorationConfig.eta = 1.5 is out of range"),
    (S + ["--set", "exploration.reading=[1]"], "ExplorationConfig.reading = [1] is not allowed"),
    (S + ["--set", "exploration.period_episodes=1.5"], "must be an integer"),
    (S + ["--set", "exploration.action_noise=-1"], "ExplorationConfig.action_noise = -1"),
    (S + ["--set", "exploration.nosuch=1"], "ExplorationConfig has no field 'nosuch'"),
    # --set: env_overrides
    (S + ["--set", 'env_overrides={"density": "abc"}'], "SceneParams.density = 'abc' must be"),
    (S + ["--set", 'env_overrides={"density": -5}'], "SceneParams.density = -5"),
    (S + ["--set", 'env_overrides={"nosuch": 1}'], "EnvParams has no field 'nosuch'"),
    (S + ["--set", "env_overrides=5"], "TrainConfig.env_overrides = 5 must be an object"),
    (S + ["--set", "env_overrides.dt=0"], "EnvParams.dt = 0 is out of range"),
    (S + ["--set", "env_overrides.density=[30, 40]"], "['density'] = [30, 40] must be one"),
    (S + ["--set", "env_overrides.density=Infinity"], "must be one finite number"),
    (S + ["--set", "env_overrides.max_steps=1.5"], "['max_steps'] = 1.5 must be an integer"),
    # --out, --resume, --tensorboard
    (S + ["--tensorboard"], "--tensorboard needs --out"),
    (S + ["--resume"], "--resume needs --out"),
    (S + ["--out", "{blocker}"], "is a file, not a folder"),
    (S + ["--out", "{blocker}/sub"], "is a file, not a folder"),
    (S + ["--out", ""], "must not be empty"),
    (S + ["--out", "{done_run}"], "already holds a training run (policy.ckpt)"),
    (S + ["--out", "{done_run}", "--resume"], "no state.ckpt to resume from"),
    (S + ["--out", "{truncated_run}", "--resume"], "truncated"),
    (S + ["--out", "{foreign_run}", "--resume"], "not a hybridhrl checkpoint"),
    (S + ["--out", "{policy_as_state_run}", "--resume"], "holds 'policy', not a training state"),
    (S + ["--out", "{other_run}", "--resume", "--scenario", "go-straight"],
     "was written for another config"),
    (S + ["--out", "{other_run}"], "pass --resume to continue it"),
    # --agent ppo (the peer learner): its own presets, fields and no resume
    (P, "--agent ppo needs --out"),
    (P + ["--out", "o", "--resume"], "--resume is not available with --agent ppo"),
    (P + ["--out", "o", "--tensorboard"], "--tensorboard is not available with --agent ppo"),
    (P + ["--out", "o", "--preset", "{bad_json}"], "with --agent ppo choose one of smoke"),
    (P + ["--out", "o", "--steps", "1000"], "PPOConfig.total_steps = 1000 must be a multiple"),
    (P + ["--out", "o", "--set", "learning_rate=-1"], "PPOConfig.learning_rate = -1"),
    (P + ["--out", "o", "--set", "network.dropout=0.1"], "unknown field 'network.dropout'"),
    (P + ["--out", "o", "--set", "gama=0.9"], "unknown field 'gama'"),
    (P + ["--out", "o", "--set", "network=5"], "--set network=5: network must be an object"),
    (P + ["--out", "{done_run}"], "already holds a training run (policy.ckpt)"),
    (["--agent", "pqn", "--preset", "smoke"], "--agent pqn needs --out"),
    (["--agent", "pqn", "--out", "o", "--set", "td_lambda=2"], "PQNConfig.td_lambda = 2"),
    (["--agent", "pqn", "--out", "o", "--set", "network.activation=tanh"],
     "network.activation must be 'relu'"),
    # --agent distill (the distilled planner): its own presets and fields, the left turn only
    (D, "--agent distill needs --out"),
    (D + ["--out", "o", "--resume"], "--resume is not available with --agent distill"),
    (D + ["--out", "o", "--steps", "1000"], "--steps is not available with --agent distill"),
    (D + ["--out", "o", "--preset", "quick.json"], "with --agent distill choose one of paper"),
    (D + ["--out", "o", "--scenario", "go-straight"], "the left turn only"),
    (D + ["--out", "o", "--set", "rounds=0"], "DistillConfig.rounds = 0 must be an integer"),
    (D + ["--out", "o", "--set", "taus=[0.2, 2]"], "DistillConfig.taus = [0.2, 2]"),
    (D + ["--out", "o", "--set", "observation=eyes"], "DistillConfig.observation = 'eyes'"),
    (D + ["--out", "o", "--set", "network.dropout=0.1"], "unknown field 'network.dropout'"),
    (D + ["--out", "o", "--set", "futurs=4"], "unknown field 'futurs'"),
    (D + ["--out", "o", "--set", "network=[8]"], "--set network=[8]: network must be an object"),
    (D + ["--out", "{done_run}"], "already holds a training run (policy.ckpt)"),
]


@pytest.fixture
def runs(tmp_path, ckpts):
    """Presets and run folders in the working folder for the MISTAKES table."""
    (tmp_path / "bad.json").write_text("{num_envs: 4")
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "dir.json").mkdir()
    (tmp_path / "block.json").write_text(json.dumps({"per_scenario": {"left_turn": 3}}))
    folders = {}
    for name, files in (("done_run", {"policy.ckpt": "lt_run/policy.ckpt"}),
                        ("truncated_run", {"state.ckpt": "truncated.ckpt"}),
                        ("foreign_run", {"state.ckpt": "foreign.ckpt"}),
                        ("policy_as_state_run", {"state.ckpt": "gs.ckpt"}),
                        ("other_run", {"state.ckpt": "state.ckpt"})):
        (tmp_path / name).mkdir()
        for dst, src in files.items():
            shutil.copy(ckpts / src, tmp_path / name / dst)
        folders[name] = tmp_path / name
    return {"bad_json": tmp_path / "bad.json", "list_json": tmp_path / "list.json",
            "dir_json": tmp_path / "dir.json", "bad_block_json": tmp_path / "block.json",
            **folders}


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker, runs):
    refused(["train", *expand(argv, blocker=blocker, **runs)], words)


def test_tensorboard_without_tensorboardx_is_refused(refused, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # import fails as if not installed
    refused(["train", "--preset", "smoke", "--tensorboard", "--out", str(tmp_path / "run")],
            "hybridhrl[tensorboard]")


def test_parse_overrides():
    over = train_cmd.parse_overrides(["num_envs=4", "exploration.eta=0.9", "agent=ddqn",
                                      "network.hidden=[8,8]", "network.lookahead=6",
                                      'env_overrides={"density": 30}', "observation=paper"])
    assert over == {"num_envs": 4, "exploration": {"eta": 0.9}, "agent": "ddqn",
                    "network": {"hidden": [8, 8], "lookahead": 6},
                    "env_overrides": {"density": 30}, "observation": "paper"}
    with pytest.raises(UserError, match="FIELD=VALUE"):
        train_cmd.parse_overrides(["x"])


def test_resume_of_a_matching_state_passes_the_checks(tmp_path, ckpts):
    """--resume over a run whose state.ckpt was written for the same config is accepted;
    an empty or new folder starts afresh (the same command line can be rerun)."""
    import argparse

    from hybridhrl.train.config import load_preset

    header_config = load_preset("smoke", scenario="left_turn", agent="hybrid2", num_seeds=2,
                                network={"hidden": [8]})
    (tmp_path / "run").mkdir()
    shutil.copy(ckpts / "state.ckpt", tmp_path / "run" / "state.ckpt")
    train_cmd.check_out(tmp_path / "run", header_config, resume=True)
    longer = header_config.replace(total_steps=header_config.total_steps * 2)
    train_cmd.check_out(tmp_path / "run", longer, resume=True)  # --steps may grow
    train_cmd.check_out(tmp_path / "new", header_config, resume=True)
    assert not (tmp_path / "new").exists()
    args = argparse.Namespace(set=["network.hidden=[8]"], seeds=2, steps=None, reading=None,
                              preset="smoke", scenario="left-turn", agent="hybrid2")
    assert train_cmd.build_config(args) == header_config


def test_tiny_run_leaves_checkpoint_curves_and_eval(tmp_path, capsys):
    out = tmp_path / "run"
    sets = ["num_envs=2", "total_steps=12", "chunk_steps=4", "replay_capacity=64",
            "batch_size=8", "warmup_steps=2", "target_period=3", "num_seeds=2",
            "network.hidden=[8]", "exploration.period_episodes=1", "ensemble_size=2"]
    args = ["--preset", "smoke", "--scenario", "go_straight", "--agent", "hybrid2",
            "--out", str(out), "--no-progress", "--seed", "0", "--tensorboard"]
    for s in sets:
        args += ["--set", s]
    from hybridhrl import cli

    assert cli.main(["train", *args]) == 0
    for name in ("state.ckpt", "policy.ckpt", "curves.csv", "eval.json", "eval_seed1.json",
                 "eval_ensemble0.json", "summary.json"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "eval.json").read_text())
    assert doc["episodes"] == 500 and set(doc["metrics"]) >= {"success", "collision"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_eval"]["success"]["per_seed"].__len__() == 2
    assert summary["final_eval_ensemble"]["success"]["per_seed"].__len__() == 1
    assert json.loads((out / "eval_ensemble0.json").read_text())["train_seeds"] == [0, 1]
    printed = capsys.readouterr().out
    assert "trained hybrid2 on go_straight" in printed
    assert "ensembles of 2 seeds: success" in printed
    # The closing summary leads with the README's four figures, then the other columns.
    lines = printed.splitlines()
    head = lines[[i for i, ln in enumerate(lines) if ln.startswith("trained ")][0] + 1]
    assert [w for w in head.split() if not w[0].isdigit()] == [
        "success", "forced", "brake", "safe", "success", "comfortable"], head
    assert "collision" in printed and "steering reward" in printed
    for s in (0, 1):  # one TensorBoard run per seed, written during training
        assert list((out / "tensorboard" / f"seed{s}").glob("events.out.tfevents.*")), s
    # The evaluation harness loads the checkpoint as a policy.
    from hybridhrl.evaluate.policies import load_policy

    pol = load_policy(str(out / "policy.ckpt"), "go_straight")
    assert pol.spec.architecture == "hybrid2"
    with pytest.raises(ValueError, match="trained on 'go_straight'"):
        load_policy(str(out / "policy.ckpt"), "left_turn")
    from hybridhrl.agents.networks import MeanQ

    ens = load_policy(str(out / "policy.ckpt"), "go_straight", ensemble=True)
    assert isinstance(ens.nets.behavior, MeanQ)
    assert ens.nets.behavior.stacked.mlp.layers[0].weight.shape[0] == 2  # both seeds
    with pytest.raises(ValueError, match="not a checkpoint"):
        load_policy("rule", "go_straight", ensemble=True)
    seed1 = load_policy(str(out / "policy.ckpt"), "go_straight", train_seed=1)
    w0, w1 = (p.nets.behavior.mlp.layers[0].weight for p in (pol, seed1))
    assert w0.shape == w1.shape and not bool((w0 == w1).all())  # another seed's networks
    for kw, match in (({"train_seed": 2}, "train_seed = 2 is out of range"),
                      ({"train_seed": 1, "ensemble": True}, "one or the other")):
        with pytest.raises(ValueError, match=match):
            load_policy(str(out / "policy.ckpt"), "go_straight", **kw)
    with pytest.raises(ValueError, match="train_seed: policy 'rule' is not a checkpoint"):
        load_policy("rule", "go_straight", train_seed=0)
    result = tmp_path / "seed1.json"
    assert cli.main(["evaluate", "--policy", str(out / "policy.ckpt"), "--train-seed", "1",
                     "--episodes", "2", "--out", str(result), "--no-paper"]) == 0
    doc = json.loads(result.read_text())
    assert doc["train_seed"] == 1 and doc["policy"].endswith("(seed 1)")


def test_the_validation_line_gives_each_seeds_best_its_chunk_and_last():
    v = {"best": [0.955, 0.9], "best_chunk": [84, 9], "last": [0.775, 0.9]}
    assert train_cmd.validation_line(v) == ("validation safe success per seed, best (chunk) / "
                                            "last: 95.5 (84) / 77.5, 90.0 (9) / 90.0")
