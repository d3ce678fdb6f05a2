"""How much of the test set can a tuned rule solve at all? (a ceiling for gap-acceptance policies)

    python -m hybridhrl.evaluate.ceiling --scenario left-turn [--density 90] [--episodes 500]

Runs the rule with every threshold combination of the tuning grid (`evaluate.tune.GRIDS`) on
the test cases and reports, besides the best single setting, the share of cases that *some*
setting solves (`any_success`, an oracle that picks the threshold per case after the fact).
When even that oracle fails on a case, no waiting-then-going policy of the rule's family
finds a safe gap there before the timeout: the traffic, not the decision rule, caps success.
Go straight also reports the hard cases (the ego's own lane blocked), where a merge is needed.

With `--policy NAME_OR_CHECKPOINT` the policy runs on the same cases and the report says where
its failures lie: the share of its failed cases that some rule setting solves (failures the
traffic does not force), its success on the cases no setting solves, and the share of cases
solved by it or by some setting (a lower bound on what the traffic allows).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from hybridhrl.agents.rule import RulePolicy, RuleThresholds
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.evaluate.policies import env_for, load_policy
from hybridhrl.evaluate.rollout import SUCCESS, as_dynamic, case_keys, rollout
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
from hybridhrl.evaluate.sweep import density_params
from hybridhrl.evaluate.tune import GRIDS, grid_points
from hybridhrl.scenarios.base import canonical_name


def rule_ceiling(scenario: str, params=None, *, episodes: int = NUM_TEST_CASES,
                 seed: int = EVAL_SEED, grid: dict | None = None, policy=None) -> dict:
    """Success of every grid point and of the per-case oracle over them.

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hybridhrl.evaluate.ceiling",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="left_turn")
    ap.add_argument("--density", type=float, default=None,
                    help="traffic density [veh/km/lane] (default: the calibrated one)")
    ap.add_argument("--episodes", type=int, default=NUM_TEST_CASES)
    ap.add_argument("--policy", default=None,
                    help="also place this policy's failures (a name such as 'rule', or a "
                         "checkpoint / `hybridhrl train --out` folder)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args(argv)
    try:
        name = canonical_name(args.scenario)
        if name not in GRIDS:
            raise ValueError(f"scenario = {args.scenario!r} is not allowed; choose one of "
                             f"{sorted(GRIDS)}")
        if args.episodes < 1:
            raise ValueError(f"--episodes = {args.episodes} must be >= 1")
        params = None if args.density is None else density_params(name, args.density)
        policy = None if args.policy is None else load_policy(args.policy, name)
    except (ValueError, OSError) as err:  # a CheckpointError is a ValueError
        print(f"ceiling: error: {err}", file=sys.stderr)
        return 2
    res = rule_ceiling(name, params, episodes=args.episodes, policy=policy)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{name}: best single threshold setting {100 * res['best_single']:.1f} % "
          f"{res['best_thresholds']}; solved by some setting {100 * res['any_success']:.1f} %")
    if res["hard_any_success"] is not None:
        print(f"  own lane blocked ({100 * res['hard_share']:.0f} % of cases): solved by some "
              f"setting {100 * res['hard_any_success']:.1f} %")
    v = res["policy"]
    if v is not None:
        pct = lambda x: "-" if x is None else f"{100 * x:.1f} %"  # noqa: E731
        print(f"  {args.policy}: success {pct(v['success'])}; of its failures some setting "
              f"solves {pct(v['failures_rule_solvable'])}; success where no setting does "
              f"{pct(v['success_where_unsolved'])}; solved by it or some setting "
              f"{pct(v['union_success'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
