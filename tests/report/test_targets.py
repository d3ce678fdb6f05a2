"""The targets section: met or missed against the paper's figures, by how much, and where a
policy's failures lie against the oracle's safe solutions."""

from __future__ import annotations

import numpy as np
import pytest

from hybridhrl.report import targets as tg


def test_the_targets_are_the_papers_figures():
    assert tg.paper_success("left_turn", "hybrid2") == pytest.approx(0.988)
    assert tg.paper_success("go_straight", "hybrid3") == pytest.approx(0.956)
    assert tg.paper_success("go_straight", "hybrid2") == pytest.approx(0.847)


def test_verdict_measures_the_gap_on_the_wrong_side_only():
    v = tg.verdict([0.95, 0.95, 0.95], 0.988)
    assert not v["met"] and v["gap"] == pytest.approx(0.038) and not v["inside"]
    assert v["mean"] == v["low"] == v["high"] == pytest.approx(0.95)
    assert tg.verdict([0.99, 1.0], 0.988)["met"] and tg.verdict([0.99], 0.988)["gap"] == 0.0
    below = tg.verdict([0.01, 0.03], 0.02, at_most=True)
    assert below["met"]  # the mean 0.02 is at the bound
    above = tg.verdict([0.10, 0.12], 0.02, at_most=True)
    assert not above["met"] and above["gap"] == pytest.approx(0.09)
    wide = tg.verdict([0.90, 1.0, 0.92, 0.99], 0.97)
    assert not wide["met"] and wide["inside"]


def test_missed_checks_the_forced_brake_only_where_it_is_a_target():
    ok = {"success": [0.99, 0.995], "forced_brake": [0.10, 0.12]}
    assert tg.missed("left_turn", "hybrid2", ok)  # success met, forced brake 11 % > 2 %
    assert not tg.missed("go_straight", "hybrid2", {"success": [0.9], "forced_brake": [0.5]})
    assert tg.missed("go_straight", "hybrid3", {"success": [0.9], "forced_brake": [0.0]})
    assert not tg.missed("go_straight", "hybrid3", {"success": [0.96], "forced_brake": [0.01]})


RECORDS = {"outcome": ["success", "collision", "success", "timeout", "collision", "success"],
           "forced_brake": [False, False, True, False, True, True]}
ORACLE = {"episodes": 6, "unsolved_cases": [3], "unsafe_cases": [2], "solvable_safely": 4 / 6,
          "best_single": {"member": "rule, gap 3.0 s", "safe_success": 0.5}}


def test_failures_are_counted_by_kind_and_placed_against_the_oracle():
    fails = tg.failures(RECORDS)
    # a collision that also forced a brake is a collision; a forced brake is a success's flaw
    assert fails == [(1, "collision"), (2, "forced_brake"), (3, "timeout"), (4, "collision"),
                     (5, "forced_brake")]
    assert tg.first_of_each_kind(fails) == [(1, "collision"), (3, "timeout"),
                                            (2, "forced_brake")]
    np.testing.assert_array_equal(tg.safely_solvable(ORACLE), [1, 1, 0, 0, 1, 1])
    p = tg.placement(fails, ORACLE)
    assert p["cases"] == 5 and p["counts"] == {"collision": 2, "off_road": 0, "timeout": 1,
                                              "forced_brake": 2}
    assert p["oracle_solves_safely"] == pytest.approx(3 / 5)  # cases 1, 4, 5
    assert tg.placement([], ORACLE)["oracle_solves_safely"] is None


def test_the_section_says_met_missed_by_how_much_and_what_holds_it_back():
    entries = [
        {"scenario": "left_turn", "method": "hybrid2", "success": [0.95, 0.95],
         "forced_brake": [0.1, 0.1], "oracle": ORACLE,
         "seed0": {**tg.placement(tg.failures(RECORDS), ORACLE),
                   "brakes": {"episodes": 3, "by_source": [("oncoming straight", 2 / 3),
                                                           ("from the left right turn", 1 / 3)],
                              "decel": 4.84, "time": 5.2, "ego_speed": 7.25}},
         "gifs": [("target_left_turn_hybrid2_collision.gif", "left turn, seed 0: collision")]},
        {"scenario": "go_straight", "method": "hybrid2", "success": [0.85, 0.86],
         "forced_brake": [0.2, 0.2], "oracle": None, "seed0": None, "gifs": []},
    ]
    text = "\n".join(tg.target_section(entries))
    assert "### Left turn, HybridHRL 2-layer" in text
    assert ("- success 95.0 [95.0, 95.0] % vs the paper's 98.8 %: **missed by 3.8 points** "
            "(the target lies outside the interval).") in text
    assert "- forced brake 10.0 [10.0, 10.0] % vs at most 2.0 %: **missed by 8.0 points**" in text
    assert "The oracle solves 66.7 % of the first 6 test cases safely" in text
    assert "holds the target out of reach" in text  # 66.7 % < 98.8 %
    assert ("Seed 0 falls short of a safe success on 5 of these cases (collision 2, timeout 1, "
            "forced brake 2); the oracle solves 60.0 % of them safely") in text
    assert ("- Its 3 episodes with a forced brake (failed ones included; `evaluate.brakes`, at "
            "the first hard brake of each): the braking car oncoming straight 66.7 %, from the "
            "left right turn 33.3 %; median "
            "deceleration 4.8 m/s², 5.2 s into the episode, the ego at 7.2 m/s.") in text
    assert "![left turn, seed 0: collision](target_left_turn_hybrid2_collision.gif)" in text
    gs = text.split("### Go straight, HybridHRL 2-layer")[1]
    assert "vs the paper's 84.7 %: **met**." in gs and "forced brake" not in gs
    assert "No run" in "\n".join(tg.target_section([]))
