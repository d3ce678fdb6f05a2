"""`hybridhrl results`: every mistake (missing, damaged or foreign run folders and JSONs,
output paths) refused in one line; runs and evaluation JSONs mix in one table."""

from __future__ import annotations

import json

import pytest

from hybridhrl import cli

from .conftest import expand

SUMMARY = {"config": {"scenario": "left_turn", "agent": "hybrid2", "num_seeds": 2,
                      "total_steps": 80000},
           "wall_s": 300.0, "steps_per_env": 80000,
           "final_eval": {"success": {"mean": 0.6, "std": 0.05, "per_seed": [0.55, 0.65]}}}


def _run(folder, summary=SUMMARY):
    folder.mkdir()
    text = summary if isinstance(summary, str) else json.dumps(summary)
    (folder / "summary.json").write_text(text)
    return folder


@pytest.fixture
def files(tmp_path):
    """Run folders and JSONs, good and bad, in the working folder."""
    good = _run(tmp_path / "good")
    (tmp_path / "no_summary").mkdir()
    _run(tmp_path / "not_json", "{config")
    _run(tmp_path / "a_list", [1, 2])
    _run(tmp_path / "no_eval", {**SUMMARY, "final_eval": {}})
    _run(tmp_path / "no_config", {k: v for k, v in SUMMARY.items() if k != "config"})
    _run(tmp_path / "zero_seeds", {**SUMMARY, "config": {**SUMMARY["config"], "num_seeds": 0}})
    (tmp_path / "eval_bad.json").write_text("not json")
    (tmp_path / "eval_no_metrics.json").write_text(json.dumps({"scenario": "left_turn",
                                                                "policy": "rule"}))
    (tmp_path / "eval_bad_metric.json").write_text(json.dumps(
        {"scenario": "left_turn", "policy": "rule", "metrics": {"success": "high"}}))
    return {"good": good, "tmp": tmp_path}


MISTAKES = [
    ([], "give at least one RUN_DIR or --eval JSON"),
    (["{tmp}/missing"], "no such folder"),
    (["{tmp}/eval_bad.json"], "no such folder"),  # a file is not a run folder
    (["{tmp}/no_summary"], "summary.json does not exist"),
    (["{tmp}/not_json"], "not a readable JSON file"),
    (["{tmp}/a_list"], "holds a JSON list"),
    (["{tmp}/no_eval"], "has no final_eval"),
    (["{tmp}/no_config"], "no 'config'"),
    (["{tmp}/zero_seeds"], "division by zero"),
    (["{good}", "--eval", "{tmp}/missing.json"], "missing.json: no such file"),
    (["--eval", "{tmp}/eval_bad.json"], "not a readable JSON file"),
    (["--eval", "{tmp}/eval_no_metrics.json"], "no 'metrics'"),
    (["--eval", "{tmp}/eval_bad_metric.json"], "could not convert string to float"),
    (["--eval", "{tmp}/good"], "not a readable JSON file"),  # a folder is not a JSON
    (["{good}", "--out", "table.txt"], "must end in .md"),
    (["{good}", "--out", "{tmp}/good/summary.json/t.md"], "is a file, not a folder"),
    (["{good}", "--eval"], "expected one argument"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, files):
    refused(["results", *expand(argv, **files)], words)


def test_runs_and_evaluations_mix_in_one_table(tmp_path, capsys, files):
    rule = tmp_path / "rule.json"
    rule.write_text(json.dumps({"results": [
        {"scenario": "left_turn", "policy": "rule",
         "metrics": {"success": 0.476, "time_to_cross": None}}]}))
    out = tmp_path / "tables" / "results.md"
    assert cli.main(["results", str(files["good"]), "--eval", str(rule), "--rule", str(rule),
                     "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("| rule | 1 |") == 2 and "47.6 |" in printed  # --rule: the old name
    assert "| hybrid2 (80k steps/env) | 2 |" in printed
    assert "| 60.0 ± 5.0 | - | - | - | 150 |" in printed
    assert out.read_text() == printed
