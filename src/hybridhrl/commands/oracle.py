"""`hybridhrl oracle`: which test cases a careful driver can solve, and solve safely.

    hybridhrl oracle --scenario left-turn [--density D] [--episodes 500] [--policy RUN_DIR]

Runs the privileged go-at-step-k family and the rule's whole threshold grid on the test
cases (`hybridhrl.evaluate.oracle`): the share of cases some member solves, and solves without
forcing a background car into a hard brake, and the indices of the cases none solves (render
one with `hybridhrl render --case I`). With `--policy`, also where that policy's failures lie
and its forced brakes taken apart (which car braked, how hard, when: `evaluate.brakes`).
"""

from __future__ import annotations

import json

from hybridhrl.agents.names import policy_choices
from hybridhrl.commands import (
    UserError,
    add_cases_arguments,
    add_scenario_argument,
    check_density,
    check_output_file,
    check_policy,
    density_type,
    int_in,
    progress,
)


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=False, default="left-turn")
    parser.add_argument("--density", type=density_type(), default=None, metavar="VEH_PER_KM",
                        help="traffic density [veh/km/lane] (default: the calibrated one)")
    add_cases_arguments(parser)
    parser.add_argument("--policy", default=None, metavar="NAME",
                        help=f"also place this policy's failures: {policy_choices(None)}, or a "
                        "checkpoint (RUN_DIR or RUN_DIR/policy.ckpt)")
    parser.add_argument("--train-seed", type=int_in(0), default=None, metavar="I",
                        help="with a checkpoint --policy: its training seed I (default: 0)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="also write the result as JSON (.json)")


def run(args) -> int:
    name = args.scenario.replace("-", "_")
    params = check_density(name, args.density)
    if args.train_seed is not None and args.policy is None:
        raise UserError("--train-seed needs --policy (a checkpoint)")
    policy = None if args.policy is None else check_policy(args.policy, name,
                                                           train_seed=args.train_seed)
    out = None if args.out is None else check_output_file(args.out, (".json",))

    from hybridhrl._io import atomic_write_json
    from hybridhrl.evaluate.oracle import format_oracle, oracle_rollouts, solvability
    from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES

    episodes = NUM_TEST_CASES if args.episodes is None else args.episodes
    seed = EVAL_SEED if args.seed is None else args.seed
    total = oracle_rollouts(name, params, with_policy=policy is not None)
    with progress(total, f"oracle {args.scenario}", unit="policy") as bar:
        res = solvability(name, params, episodes=episodes, seed=seed, policy=policy,
                          progress=bar.update)
    print(json.dumps(res, indent=2) if args.json else format_oracle(res, args.policy))
    if out is not None:
        atomic_write_json(out, res)
        print(f"wrote {out}")
    return 0
