"""Threshold grid search plumbing and the tuned presets."""

from __future__ import annotations

import dataclasses
import json

import pytest

from hybridhrl.agents.rule import RuleThresholds, tuned_preset_path, tuned_thresholds
from hybridhrl.evaluate import tune
from hybridhrl.evaluate.seeds import EVAL_SEED, TUNE_SEED


def test_grid_points_cover_the_product():
    pts = tune.grid_points({"a": (1, 2), "b": (3, 4, 5)})
    assert len(pts) == 6 and {"a": 2, "b": 5} in pts


def test_preset_round_trip(tmp_path):
    th = RuleThresholds(lt_time_gap=1.7, gs_gap_ahead=4.0)
    path = tmp_path / "rule.json"
    tune.write_preset(path, "left-turn", th, {"return": 1.0}, episodes=10, seed=TUNE_SEED,
                      density=50.0, grid={"lt_time_gap": (1.0, 1.7)})
    doc = json.loads(path.read_text())
    # The command that reproduces it (the shipped presets keep their historic strings).
    assert doc["scenario"] == "left_turn" and doc["command"] == (
        f"hybridhrl tune --scenario left-turn --episodes 10 --seed {TUNE_SEED} --density 50 "
        f"--out {path}")
    tune.write_preset(path, "left-turn", th, {}, episodes=1, seed=1, density=42.25, grid={},
                      command="given by hand")
    assert json.loads(path.read_text())["command"] == "given by hand"
    tune.write_preset(path, "left-turn", th, {"return": 1.0}, episodes=10, seed=TUNE_SEED,
                      density=50.0, grid={"lt_time_gap": (1.0, 1.7)})
    # Only the scenario's own thresholds are stored; the others keep the code defaults.
    assert doc["thresholds"] == {"lt_time_gap": 1.7}
    assert tuned_thresholds("left_turn", path) == RuleThresholds(lt_time_gap=1.7)


@pytest.mark.parametrize("scenario", ["left_turn", "go_straight"])
def test_shipped_presets_match_the_code_defaults(scenario):
    """The tuned thresholds ship with the package (hybridhrl/configs, with their command) and
    as code defaults."""
    path = tuned_preset_path(scenario)
    assert path.is_file() and path.parent.parent.name == "hybridhrl"
    doc = json.loads(path.read_text())
    assert doc["tuning"]["seed"] == TUNE_SEED != EVAL_SEED
    prefix = "lt_" if scenario == "left_turn" else "gs_"
    default = RuleThresholds()
    for f in dataclasses.fields(RuleThresholds):
        if f.name.startswith(prefix):
            assert doc["thresholds"][f.name] == pytest.approx(getattr(default, f.name)), f.name
