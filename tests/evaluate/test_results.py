"""The results table over training runs and evaluation JSONs."""

from __future__ import annotations

import json

import pytest

from hybridhrl.evaluate.results import eval_rows, markdown, run_row, run_rows


def _summary(tmp_path, name="run"):
    folder = tmp_path / name
    folder.mkdir()
    final = {"success": {"mean": 0.6, "std": 0.05, "per_seed": [0.55, 0.65]},
             "collision": {"mean": 0.3, "std": 0.1, "per_seed": [0.2, 0.4]},
             "steps": {"mean": 101.4, "std": 3.0, "per_seed": [98.4, 104.4]},
             "comfortable": {"mean": 0.2, "std": 0.02, "per_seed": [0.18, 0.22]}}
    doc = {"config": {"scenario": "left_turn", "agent": "hybrid2", "num_seeds": 2,
                      "total_steps": 80000},
           "wall_s": 300.0, "steps_per_env": 80000, "final_eval": final}
    (folder / "summary.json").write_text(json.dumps(doc))
    return folder


def test_run_row_and_markdown(tmp_path):
    row = run_row(_summary(tmp_path))
    assert row["label"] == "hybrid2 (80k steps/env)" and row["wall_per_seed"] == 150.0
    text = markdown([row])
    line = [ln for ln in text.splitlines() if ln.startswith("| hybrid2")][0]
    assert "60.0 ± 5.0" in line and "30.0 ± 10.0" in line and "101 ± 3" in line
    assert "| 20.0 ± 2.0 | 150 |" in line and "| Comfortable [%] | wall/seed [s] |" in text
    assert "| 150 |" in line and "**left_turn**" in text


def test_a_run_with_seed_ensembles_adds_their_row(tmp_path):
    folder = _summary(tmp_path)
    doc = json.loads((folder / "summary.json").read_text())
    doc["config"]["ensemble_size"] = 2
    doc["final_eval_ensemble"] = {"success": {"mean": 0.7, "std": 0.0, "per_seed": [0.7]}}
    (folder / "summary.json").write_text(json.dumps(doc))
    seeds, ens = run_rows(folder)
    assert seeds == run_row(folder)
    assert ens["label"] == "hybrid2 (80k steps/env), ensembles of 2 seeds"
    assert ens["seeds"] == 1 and ens["wall_per_seed"] == 300.0
    line = [ln for ln in markdown([ens]).splitlines() if ln.startswith("| hybrid2")][0]
    assert "| 70.0 |" in line  # one ensemble: no spread


def test_eval_rows_leave_metrics_without_a_value_empty(tmp_path):
    """time_to_cross is None when nothing succeeded: an empty cell, not an error."""
    path = tmp_path / "e.json"
    path.write_text(json.dumps({"scenario": "go_straight", "policy": "rule",
                                "metrics": {"success": 0.0, "time_to_cross": None}}))
    (row,) = eval_rows(path)
    assert row["metrics"] == {"success": (0.0, 0.0)}


@pytest.mark.parametrize("doc, words", [
    ([1, 2], "holds a JSON list"),
    ({"config": {}, "final_eval": {"success": {"mean": 1}}}, "no 'num_seeds'"),
    ({"final_eval": {"success": {"mean": 1, "std": 0}}}, "no 'config'"),
    ({"config": {"scenario": "left_turn", "agent": "a", "num_seeds": 0, "total_steps": 1},
      "wall_s": 1.0, "final_eval": {"success": {"mean": 1, "std": 0}}}, "division by zero"),
])
def test_malformed_summaries_are_value_errors_naming_the_file(tmp_path, doc, words):
    (tmp_path / "summary.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=words) as err:
        run_rows(tmp_path)
    assert "summary.json" in str(err.value)
