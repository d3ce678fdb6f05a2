"""Tables I and II: the formatter against hand-built per-seed metrics."""

from __future__ import annotations

from hybridhrl.report.tables import (
    beats_baselines,
    cell,
    comparisons,
    scenario_table,
    world_table,
)


def _metrics(success, collision=0.0):
    return {"success": success, "collision": [collision] * len(success),
            "steps": [100.0] * len(success), "forced_brake": [0.25] * len(success)}


def test_cells_are_mean_and_interval_in_the_columns_units():
    assert cell([0.5], "rate") == "50.0"
    assert cell([0.9, 0.9], "rate") == "90.0 [90.0, 90.0]"
    assert cell([120.4, 120.4], "step") == "120 [120, 120]"
    assert cell(None, "rate") == "-"


def test_table_has_our_rows_then_the_papers_and_our_extra_columns():
    results = {"rule": _metrics([0.5]), "hybrid2": _metrics([0.9, 0.9])}
    text = scenario_table("left_turn", results)
    lines = text.splitlines()
    assert lines[0].startswith("**Table I: left turn**")
    assert "Forced brake [%]" in lines[2] and "Safe success [%]" in lines[2]
    assert lines[2].endswith("| Comfortable [%] |")
    assert lines[4].startswith("| rule | 1 |") and "| 50.0 | 25.0 | - |" in lines[4]
    assert lines[5].startswith("| HybridHRL 2-layer | 2 |")
    assert "| 90.0 [90.0, 90.0] |" in lines[5]
    assert lines[6].startswith("| paper: Rule | - |") and "| 51.6 | - | - |" in lines[6]
    assert lines[7].startswith("| paper: HybridHRL | - |") and "| 98.8 |" in lines[7]


def test_orderings_say_whether_they_agree_with_the_paper():
    agree = comparisons("left_turn", {"rule": _metrics([0.5]), "hybrid2": _metrics([0.9, 0.8])})
    assert len(agree) == 1 and "**agrees**" in agree[0] and "= 1.00" in agree[0]
    differ = comparisons("go_straight", {"rule": _metrics([0.95]),
                                         "hybrid2": _metrics([0.7, 0.8]),
                                         "hybrid3": _metrics([0.9, 0.97])})
    assert len(differ) == 3
    assert "**differs**" in differ[0] and "**differs**" not in differ[2]
    assert "P(hybrid3 > rule) over seed pairs = 0.50" in differ[1]
    line = beats_baselines("go_straight", {"rule": _metrics([0.95]),
                                           "hybrid3": _metrics([0.9, 0.97])})
    assert line == ["- P(HybridHRL 3-layer > rule) = 0.50."]


def test_the_worlds_parameters_are_one_row_each_with_a_column_per_scenario():
    world = {"left_turn": {".dt": 0.1, ".traffic.idm.max_decel": 8.0},
             "go_straight": {".dt": 0.1, ".scene.density": 12.5}}
    lines = world_table(world)
    assert lines[0].startswith("<details>") and lines[-1] == "</details>"
    assert lines[2] == "| parameter | left turn | go straight |"
    assert lines[4:7] == ["| `dt` | 0.1 | 0.1 |", "| `traffic.idm.max_decel` | 8 | - |",
                          "| `scene.density` | - | 12.5 |"]
