"""The rule-family ceiling: per-case oracle over the threshold grid."""

from __future__ import annotations

from hybridhrl.env.params import default_params
from hybridhrl.evaluate.ceiling import ceiling_rollouts, format_ceiling, rule_ceiling


def test_oracle_is_at_least_every_single_setting():
    params = default_params("go_straight", max_steps=120)  # short episodes: a fast test
    grid = {"gs_gap_ahead": (1.0, 10.0), "gs_gap_behind": (1.0,), "gs_behind_time": (0.0,)}
    res = rule_ceiling("go_straight", params, episodes=12, grid=grid)
    assert len(res["points"]) == 2 and res["any_success"] > 0
    singles = [p["success"] for p in res["points"]]
    assert res["best_single"] == max(singles)
    assert max(singles) <= res["any_success"] <= min(1.0, sum(singles))
    assert 0.0 < res["hard_share"] < 1.0 and res["hard_any_success"] is not None
    assert res["best_thresholds"]["gs_gap_ahead"] in (1.0, 10.0)


def test_a_rule_setting_as_policy_sits_inside_the_oracle():
    import dataclasses

    from hybridhrl.agents.rule import RulePolicy, RuleThresholds

    params = default_params("go_straight", max_steps=150)
    grid = {"gs_gap_ahead": (1.0, 40.0), "gs_gap_behind": (1.0,), "gs_behind_time": (0.0,)}
    res = None
    for first in (1.0, 40.0):  # the policy is each grid point in turn, first and last
        policy = RulePolicy("go_straight", dataclasses.replace(
            RuleThresholds(), gs_gap_ahead=first, gs_gap_behind=1.0, gs_behind_time=0.0))
        res = rule_ceiling("go_straight", params, episodes=12, grid=grid, policy=policy)
        point = [p for p in res["points"] if p["gs_gap_ahead"] == first][0]
        assert res["policy"]["success"] == point["success"]  # the same setting, same cases
    assert res["points"][0]["success"] != res["points"][1]["success"]  # the check can fail
    v = res["policy"]
    assert v["union_success"] == res["any_success"]  # its successes are the oracle's
    assert v["success_where_unsolved"] in (None, 0.0)
    if v["failures_rule_solvable"] is not None:
        assert 0.0 <= v["failures_rule_solvable"] <= 1.0


def test_progress_counts_every_rollout_and_the_report_names_the_policy():
    import dataclasses

    from hybridhrl.agents.rule import RulePolicy, RuleThresholds

    params = default_params("go_straight", max_steps=120)  # as above: no new compile
    grid = {"gs_gap_ahead": (1.0, 10.0), "gs_gap_behind": (1.0,), "gs_behind_time": (0.0,)}
    policy = RulePolicy("go_straight", dataclasses.replace(RuleThresholds(), gs_gap_ahead=1.0))
    ticks = []
    res = rule_ceiling("go_straight", params, episodes=12, grid=grid, policy=policy,
                       progress=ticks.append)
    assert sum(ticks) == ceiling_rollouts("go_straight", grid, with_policy=True) == 3
    text = format_ceiling(res, "my-rule")
    assert text.startswith("go_straight: best single threshold setting")
    assert ("own lane blocked" in text) == (res["hard_any_success"] is not None)
    assert text.splitlines()[-1].startswith("  my-rule: success")
