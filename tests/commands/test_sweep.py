"""`hybridhrl sweep`: every mistake refused in one line before anything is compiled or
written; a tiny sweep prints its table and writes its JSON."""

from __future__ import annotations

import json

import pytest

from hybridhrl import cli

from .conftest import expand

L = ["--scenario", "left-turn"]
MISTAKES = [
    (["--densities", "40"], "the following arguments are required: --scenario"),
    (L, "the following arguments are required: --densities"),
    (L + ["--densities", ","], "holds no density"),
    (L + ["--densities", "3,a"], "'a' is not a number"),
    (L + ["--densities", "-5"], "out of range"),
    (L + ["--densities", "40", "500"], "'500' is out of range"),
    (L + ["--densities", "nan"], "out of range"),
    (["--scenario", "both", "--densities", "40"], "unknown scenario 'both'"),
    (L + ["--densities", "40", "--episodes", "0"], "--episodes"),
    (L + ["--densities", "40", "--tune-episodes", "5"], "--tune-episodes needs --tune"),
    (L + ["--densities", "40", "--tune", "--tune-episodes", "0"], "--tune-episodes"),
    (L + ["--densities", "40", "--seed", "x"], "not an integer"),
    (L + ["--densities", "40", "--out", "s.csv"], "must end in .json"),
    (L + ["--densities", "40", "--out", "{blocker}/s.json"], "is a file, not a folder"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker):
    refused(["sweep", *expand(argv, blocker=blocker)], words)


def test_densities_may_be_comma_or_space_separated():
    args = cli.build_parser("sweep").parse_args(
        ["sweep", "--scenario", "go-straight", "--densities", "30,40", "50"])
    assert [d for group in args.densities for d in group] == [30.0, 40.0, 50.0]


@pytest.mark.slow
def test_tiny_sweep_prints_and_writes_rows(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    assert cli.main(["sweep", "--scenario", "go-straight", "--densities", "30,60",
                     "--episodes", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "density" in printed and "30.0" in printed and "60.0" in printed
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "go_straight" and doc["episodes"] == 2
    assert [r["density"] for r in doc["rows"]] == [30.0, 60.0]
    assert set(doc["rows"][0]["metrics"]) >= {"success", "collision", "timeout"}
