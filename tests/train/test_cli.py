"""`hybridhrl train`: bad input exits 2 with one line; a tiny run leaves its files."""

from __future__ import annotations

import json

from hybridhrl.commands import train as train_cmd


def test_bad_agent_and_preset_exit_2(capsys):
    assert train_cmd.main(["--agent", "ppo"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agent" in err[0]
    assert train_cmd.main(["--preset", "enormous"]) == 2
    assert train_cmd.main(["--preset", "smoke", "--set", "num_envs=-1"]) == 2
    assert "num_envs" in capsys.readouterr().err


def test_tensorboard_without_out_exits_2(capsys):
    assert train_cmd.main(["--preset", "smoke", "--tensorboard"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--tensorboard needs --out" in err[0]


def test_tensorboard_without_tensorboardx_exits_2(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # import fails as if not installed
    assert train_cmd.main(["--preset", "smoke", "--tensorboard", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hybridhrl[tensorboard]" in err[0]
    assert not list(tmp_path.iterdir())  # refused before any work


def test_parse_overrides():
    over = train_cmd.parse_overrides(["num_envs=4", "exploration.eta=0.9", "agent=ddqn",
                                      "network.hidden=[8,8]"])
    assert over == {"num_envs": 4, "exploration": {"eta": 0.9}, "agent": "ddqn",
                    "network": {"hidden": [8, 8]}}


def test_tiny_run_leaves_checkpoint_curves_and_eval(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    sets = ["num_envs=2", "total_steps=12", "chunk_steps=4", "replay_capacity=64",
            "batch_size=8", "warmup_steps=2", "target_period=3", "num_seeds=2",
            "network.hidden=[8]", "exploration.period_episodes=1", "ensemble_size=2"]
    args = ["--preset", "smoke", "--scenario", "go_straight", "--agent", "hybrid2",
            "--out", str(out), "--no-progress", "--seed", "0", "--tensorboard"]
    for s in sets:
        args += ["--set", s]
    assert train_cmd.main(args) == 0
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
    for s in (0, 1):  # one TensorBoard run per seed, written during training
        assert list((out / "tensorboard" / f"seed{s}").glob("events.out.tfevents.*")), s
    # The evaluation harness loads the checkpoint as a policy.
    from hybridhrl.evaluate.policies import load_policy

    pol = load_policy(str(out / "policy.ckpt"), "go_straight")
    assert pol.spec.architecture == "hybrid2"
    import pytest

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
    from hybridhrl import cli

    result = tmp_path / "seed1.json"
    assert cli.main(["evaluate", "--policy", str(out / "policy.ckpt"), "--train-seed", "1",
                     "--episodes", "2", "--out", str(result), "--no-paper"]) == 0
    doc = json.loads(result.read_text())
    assert doc["train_seed"] == 1 and doc["policy"].endswith("(seed 1)")
