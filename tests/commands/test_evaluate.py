"""`hybridhrl evaluate`: every mistake (names, numbers, paths, checkpoints) refused in one
line before anything is written or compiled; a tiny run writes the stable JSON."""

from __future__ import annotations

import json

import pytest

from hybridhrl import cli

from .conftest import expand

MISTAKES = [
    (["--scenario", "roundabout"], "unknown scenario 'roundabout'"),
    (["--scenario", "left-turn", "--policy", "nope"], "unknown policy 'nope'"),
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "-3"], "out of range"),
    (["--episodes", "many"], "not an integer"),
    (["--episodes", str(10**7)], "out of range"),
    (["--seed", "-5"], "--seed"),
    (["--seed", str(2**31)], "out of range"),
    (["--out", "result.txt"], "must end in .json"),
    (["--out", "{blocker}/sub/r.json"], "is a file, not a folder"),
    (["--out", "{folder_json}"], "is a folder"),
    (["--out", "new/r.json", "--policy", "nope"], "unknown policy"),
    (["--scenario", "left-turn", "--train-seed", "1"], "not a checkpoint"),  # rule: no seeds
    (["--train-seed", "-1"], "--train-seed"),
    (["--policy", "rule", "--ensemble"], "not a checkpoint"),
    (["--policy", "{ckpts}/lt_run", "--ensemble", "--train-seed", "0"], "one or the other"),
    (["--policy", "{ckpts}/lt_run", "--train-seed", "5"], "train_seed = 5 is out of range"),
    (["--policy", "{ckpts}/truncated.ckpt"], "truncated"),
    (["--policy", "{ckpts}/foreign.ckpt"], "not a hybridhrl checkpoint"),
    (["--policy", "{ckpts}/model.pt"], "not a hybridhrl checkpoint"),
    (["--policy", "{ckpts}/empty_run"], "holds no policy.ckpt"),
    (["--policy", "{ckpts}/bad_header.ckpt"], "cannot read"),
    (["--policy", "{ckpts}/state.ckpt"], "training state"),
    (["--policy", "{ckpts}/gs.ckpt", "--scenario", "left-turn"], "trained on 'go_straight'"),
    (["--no-paper=yes"], "ignored explicit argument"),
    (["--layers", "both"], "layers"),
    (["--scenario", "left-turn", "--layers", "action"], "has no behavior layer over action"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker, ckpts, tmp_path):
    (tmp_path / "r.json").mkdir()
    refused(["evaluate", *expand(argv, blocker=blocker, ckpts=ckpts,
                                 folder_json=tmp_path / "r.json")], words)


def test_help_mentions_the_options(capsys):
    assert cli.main(["evaluate", "--help"]) == 0
    out = capsys.readouterr().out
    for word in ("--scenario", "--policy", "--episodes", "--seed", "--out"):
        assert word in out


@pytest.mark.slow
def test_tiny_run_prints_the_table_and_writes_stable_keys(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert cli.main(["evaluate", "--scenario", "go-straight", "--policy", "rule",
                     "--episodes", "3", "--seed", "11", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Collision" in text and "Out of Road" in text and "paper: Rule" in text
    assert "Comfortable" in text and "nuPlan bounds" in text
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "go_straight" and doc["policy"] == "rule"
    assert doc["episodes"] == 3 and doc["seed"] == 11
    m = doc["metrics"]
    for key in ("success", "collision", "off_road", "timeout", "behavior_reward",
                "throttle_reward", "steering_reward", "steps", "comfortable",
                "max_abs_jerk"):
        assert isinstance(m[key], float)
    assert m["success"] + m["collision"] + m["off_road"] + m["timeout"] == pytest.approx(1.0)
    assert len(doc["records"]["outcome"]) == 3
    assert len(doc["records"]["comfortable"]) == len(doc["records"]["max_abs_jerk"]) == 3
    assert doc["records"]["min_lon_accel"][0] <= doc["records"]["max_lon_accel"][0]


def test_a_checkpoint_under_both_runs_on_its_own_scenario(ckpts):
    """A run folder (not only a .ckpt path) knows its scenario."""
    from hybridhrl.commands import policy_scenarios

    assert policy_scenarios(str(ckpts / "lt_run"), "both") == ["left_turn"]
    assert policy_scenarios(str(ckpts / "gs.ckpt"), "both") == ["go_straight"]
    assert policy_scenarios("rule", "both") == ["left_turn", "go_straight"]
    assert policy_scenarios(str(ckpts / "gs.ckpt"), "left-turn") == ["left_turn"]


def test_sumo_backend_without_the_extra_names_the_install(refused, monkeypatch):
    import hybridhrl.sumo

    monkeypatch.setattr(hybridhrl.sumo, "available", lambda: False)
    refused(["evaluate", "--backend", "sumo", "--scenario", "left-turn"],
            "pip install 'hybridhrl[sumo]'")


def test_sumo_options_are_checked(refused):
    refused(["evaluate", "--backend", "vtd"], "unknown backend 'vtd'")
    refused(["evaluate", "--backend", "sumo", "--sumo-model", "wiedemann"],
            "unknown SUMO model 'wiedemann'")
    refused(["evaluate", "--sumo-model", "idm"], "--sumo-model needs --backend sumo")
    from hybridhrl.sumo import available

    if available():  # the planner's refusal comes after SUMO's own check
        refused(["evaluate", "--backend", "sumo", "--policy", "lookahead"],
                "--policy lookahead samples futures of the JAX world")


def test_a_sumo_failure_is_one_line_and_leaves_nothing_running(monkeypatch, tmp_path, capsys):
    """netconvert failing: one line naming it, exit 2, SUMO closed, its files removed."""
    pytest.importorskip("libsumo")
    import tempfile

    from hybridhrl.sumo import network
    from hybridhrl.sumo.world import SumoWorld

    from .conftest import one_error_line, tree_of

    tool = tmp_path / "netconvert"
    tool.write_text("#!/bin/sh\necho 'Error: the network is broken' >&2\nexit 1\n")
    tool.chmod(0o755)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HYBRIDHRL_JAX_CACHE", "0")
    monkeypatch.setattr(network, "sumo_binary", lambda name: str(tool))
    monkeypatch.setattr(tempfile, "tempdir", str(work))  # SUMO's files would show here
    code = cli.main(["evaluate", "--backend", "sumo", "--scenario", "left-turn",
                     "--episodes", "1"])
    line = one_error_line(capsys)
    assert code == 2
    assert "netconvert failed" in line and "the network is broken" in line
    assert tree_of(work) == set()
    assert not SumoWorld._open
