"""`hybridhrl tune`: every mistake refused in one line before anything is compiled or
written; a tiny run writes a preset that records its `hybridhrl tune` command."""

from __future__ import annotations

import json
import shlex

import pytest

from hybridhrl import cli
from hybridhrl.evaluate.seeds import EVAL_SEED

from .conftest import expand

L = ["--scenario", "left-turn"]
MISTAKES = [
    ([], "the following arguments are required: --scenario"),
    (["--scenario", "both"], "unknown scenario 'both'"),
    (["--scenario", "roundabout"], "unknown scenario"),
    (L + ["--episodes", "0"], "--episodes"),
    (L + ["--episodes", "x"], "not an integer"),
    (L + ["--seed", "-1"], "--seed"),
    (L + ["--seed", str(EVAL_SEED)], "is the test seed"),
    (L + ["--density", "-1"], "--density"),
    (L + ["--density", "500"], "out of range"),
    (L + ["--density", "abc"], "not a number"),
    (L + ["--density", "nan"], "out of range"),
    (L + ["--out", "preset.txt"], "must end in .json"),
    (L + ["--out", "{blocker}/rule.json"], "is a file, not a folder"),
    (L + ["--out", "{folder_json}"], "is a folder"),
    (L + ["--top", "-1"], "--top"),
    (L + ["--grid", "x"], "unrecognized arguments"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker, tmp_path):
    (tmp_path / "rule.json").mkdir()
    refused(["tune", *expand(argv, blocker=blocker, folder_json=tmp_path / "rule.json")], words)


@pytest.mark.slow
def test_tiny_run_writes_a_preset_with_its_command(tmp_path, capsys):
    out = tmp_path / "sub" / "rule_go_straight.json"
    argv = ["tune", "--scenario", "go-straight", "--episodes", "2", "--density", "40",
            "--top", "2", "--out", str(out)]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    assert sum(ln.startswith("{'gs_gap_ahead'") for ln in lines) == 2  # --top 2
    assert any(ln.startswith("best: {'gs_gap_ahead'") for ln in lines)
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "go_straight" and doc["tuning"]["episodes"] == 2
    assert doc["tuning"]["density"] == 40.0
    command = shlex.split(doc["command"])
    assert command[:2] == ["hybridhrl", "tune"]
    # The stored command is one this command line accepts and means the same run.
    from hybridhrl.commands import tune as tune_cmd

    parser = cli.build_parser("tune")
    args = parser.parse_args(command[1:])
    assert (args.scenario, args.episodes, args.density, args.out) == (
        "go-straight", 2, 40.0, str(out))
    assert args.seed == doc["tuning"]["seed"] and callable(tune_cmd.run)
