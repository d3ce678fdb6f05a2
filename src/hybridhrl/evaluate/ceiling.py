"""How much of the test set can a tuned rule solve at all? (a ceiling for gap-acceptance policies)

    hybridhrl ceiling --scenario left-turn [--density 90] [--episodes 500] [--policy P]

Runs the rule with every threshold combination of the tuning grid (`evaluate.tune.GRIDS`) on
the test cases and reports, besides the best single setting, the share of cases that *some*
setting solves (`any_success`, an oracle that picks the threshold per case after the fact).
When even that oracle fails on a case, no waiting-then-going policy of the rule's family
finds a safe gap there before the timeout: the traffic, not the decision rule, caps success.
Go straight also reports the hard cases (the ego's own lane blocked), where a merge is needed.

With a `policy` (`--policy NAME_OR_CHECKPOINT`) the policy runs on the same cases and the
report says where its failures lie: the share of its failed cases that some rule setting
solves (failures the traffic does not force), its success on the cases no setting solves, and
the share of cases solved by it or by some setting (a lower bound on what the traffic allows).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from hybridhrl.agents.rule import RulePolicy, RuleThresholds
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.evaluate.policies import env_for
from hybridhrl.evaluate.rollout import SUCCESS, as_dynamic, case_keys, rollout
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
from hybridhrl.evaluate.tune import GRIDS, grid_points
from hybridhrl.scenarios.base import canonical_name


def rule_ceiling(scenario: str, params=None, *, episodes: int = NUM_TEST_CASES,
                 seed: int = EVAL_SEED, grid: dict | None = None, policy=None,
                 progress: Callable[[int], object] | None = None) -> dict:
    """Success of every grid point and of the per-case oracle over them; `progress(1)` is
    called after each rollout (`ceiling_rollouts` of them).

    Returns {"points": [{thresholds..., "success"}], "best_single", "best_thresholds",
    "any_success", "hard_any_success" (go straight: own lane blocked; None otherwise),
    "hard_share"}; with a `policy` (any `agents.base.Policy`) also "policy": {"success",
    "failures_rule_solvable", "success_where_unsolved", "union_success"} (None where the
    policy never fails, or some setting solves every case).
    """
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    params = env.default_params if params is None else params
    keys = case_keys(seed, episodes)
    solved, points = [], []
    for point in grid_points(GRIDS[name] if grid is None else grid):
        rule = RulePolicy(name, as_dynamic(dataclasses.replace(RuleThresholds(), **point)))
        rec, _ = rollout(env, rule, params, keys)
        ok = np.asarray(rec.outcome) == SUCCESS
        solved.append(ok)
        points.append({**point, "success": float(ok.mean())})
        if progress is not None:
            progress(1)
    # The cases (task facts) are the same for every point: the last record tells them.
    hard = np.asarray(rec.blocked_lane) == np.asarray(rec.start_lane)
    solved = np.stack(solved)  # (points, episodes)
    best = int(np.argmax(solved.mean(axis=1)))
    any_ok = solved.any(axis=0)
    is_gs = name == "go_straight"
    versus = None
    if policy is not None:
        rec, _ = rollout(env_for(name, policy), policy, params, keys)  # same cases
        won = np.asarray(rec.outcome) == SUCCESS
        if progress is not None:
            progress(1)
        versus = {
            "success": float(won.mean()),
            "failures_rule_solvable": float(any_ok[~won].mean()) if (~won).any() else None,
            "success_where_unsolved": float(won[~any_ok].mean()) if (~any_ok).any() else None,
            "union_success": float((won | any_ok).mean()),
        }
    return {
        "scenario": name, "episodes": int(episodes), "seed": int(seed), "points": points,
        "best_single": float(solved[best].mean()),
        "best_thresholds": {k: v for k, v in points[best].items() if k != "success"},
        "any_success": float(any_ok.mean()),
        "hard_share": float(hard.mean()) if is_gs else None,
        "hard_any_success": float(any_ok[hard].mean()) if is_gs and hard.any() else None,
        "policy": versus,
    }


def ceiling_rollouts(scenario: str, grid: dict | None = None, with_policy: bool = False) -> int:
    """How many rollouts `rule_ceiling` runs (its progress total)."""
    name = canonical_name(scenario)
    return len(grid_points(GRIDS[name] if grid is None else grid)) + int(with_policy)


def format_ceiling(res: dict, policy_label: str | None = None) -> str:
    """The ceiling result as the lines `hybridhrl ceiling` prints."""
    lines = [f"{res['scenario']}: best single threshold setting {100 * res['best_single']:.1f} "
             f"% {res['best_thresholds']}; solved by some setting "
             f"{100 * res['any_success']:.1f} %"]
    if res["hard_any_success"] is not None:
        lines.append(f"  own lane blocked ({100 * res['hard_share']:.0f} % of cases): solved by "
                     f"some setting {100 * res['hard_any_success']:.1f} %")
    v = res["policy"]
    if v is not None:
        pct = lambda x: "-" if x is None else f"{100 * x:.1f} %"  # noqa: E731
        lines.append(f"  {policy_label or 'policy'}: success {pct(v['success'])}; of its "
                     f"failures some setting solves {pct(v['failures_rule_solvable'])}; "
                     f"success where no setting does {pct(v['success_where_unsolved'])}; "
                     f"solved by it or some setting {pct(v['union_success'])}")
    return "\n".join(lines)
