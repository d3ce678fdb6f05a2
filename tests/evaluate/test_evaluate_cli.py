"""`hybridhrl evaluate`: bad input exits 2 with one line; a tiny run writes the stable JSON."""

from __future__ import annotations

import json

import pytest

from hybridhrl import cli


@pytest.mark.parametrize("argv", [
    ["evaluate", "--scenario", "roundabout"],
    ["evaluate", "--scenario", "left-turn", "--policy", "nope"],
    ["evaluate", "--scenario", "left-turn", "--episodes", "0"],
    ["evaluate", "--scenario", "go-straight", "--episodes", "-3"],
    ["evaluate", "--scenario", "left-turn", "--episodes", "many"],
    ["evaluate", "--scenario", "left-turn", "--out", "result.txt"],
    ["evaluate", "--scenario", "left-turn", "--train-seed", "1"],  # the rule has no seeds
    ["evaluate", "--scenario", "left-turn", "--train-seed", "-1"],
])
def test_bad_input_exits_2_with_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and err.startswith("hybridhrl")


def test_unwritable_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli.main(["evaluate", "--scenario", "left-turn", "--out",
                     str(blocker / "sub" / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err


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
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "go_straight" and doc["policy"] == "rule"
    assert doc["episodes"] == 3 and doc["seed"] == 11
    m = doc["metrics"]
    for key in ("success", "collision", "off_road", "timeout", "behavior_reward",
                "throttle_reward", "steering_reward", "steps"):
        assert isinstance(m[key], float)
    assert m["success"] + m["collision"] + m["off_road"] + m["timeout"] == pytest.approx(1.0)
    assert len(doc["records"]["outcome"]) == 3
