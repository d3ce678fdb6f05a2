"""`hybridhrl evaluate`: a policy on a scenario's fixed test cases, in the paper's table layout.

    hybridhrl evaluate --scenario left-turn --policy rule [--episodes N] [--seed S] [--out FILE]
    hybridhrl evaluate --policy RUN_DIR/policy.ckpt [--train-seed I | --ensemble]

The test cases come from the fixed evaluation seed (`hybridhrl.evaluate.seeds.EVAL_SEED`,
disjoint from tuning and training seeds); `--out` writes the result JSON whose top-level keys
`scenario`, `policy`, `episodes`, `seed`, `metrics` are stable (see `evaluate.harness`).
"""

from __future__ import annotations

from hybridhrl.commands import (
    add_cases_arguments,
    add_scenario_argument,
    check_output_file,
    check_policy,
    int_in,
    policy_scenarios,
    progress,
)

CHUNK = 100  # episodes per compiled call (drives the progress bar)


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=True, default="both")
    parser.add_argument("--policy", default="rule", metavar="NAME",
                        help="policy: rule (default), scripted, random, or a checkpoint "
                        "(RUN_DIR or RUN_DIR/policy.ckpt from hybridhrl train; with --scenario "
                        "both it runs on the scenario it was trained on)")
    add_cases_arguments(parser)
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="write the results as JSON (.json); with --scenario both, one "
                        "document holding a list under 'results'")
    parser.add_argument("--ensemble", action="store_true",
                        help="a checkpoint: evaluate all its seeds as one policy acting on "
                        "their mean Q-values (default: its seed 0)")
    parser.add_argument("--train-seed", type=int_in(0), default=None, metavar="I",
                        help="a checkpoint: evaluate its training seed I (default: 0; "
                        "`hybridhrl train --seeds N` stores seeds 0 to N-1)")
    parser.add_argument("--no-paper", action="store_true",
                        help="do not print the paper's rows beside ours")


def run(args) -> int:
    out = None if args.out is None else check_output_file(args.out, (".json",))
    scenarios = policy_scenarios(args.policy, args.scenario)  # a checkpoint knows its scenario
    policies = {s: check_policy(args.policy, s, ensemble=args.ensemble,
                                train_seed=args.train_seed) for s in scenarios}

    from hybridhrl.evaluate.harness import enable_compilation_cache, evaluate_policy, write_result
    from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
    from hybridhrl.evaluate.tables import format_table, with_paper

    enable_compilation_cache()  # every check passed: only now is anything written
    episodes = NUM_TEST_CASES if args.episodes is None else args.episodes
    seed = EVAL_SEED if args.seed is None else args.seed
    label = args.policy
    if args.ensemble:
        label = f"{args.policy} (ensemble)"
    elif args.train_seed is not None:
        label = f"{args.policy} (seed {args.train_seed})"
    docs = []
    for scenario in scenarios:
        with progress(episodes, f"{scenario} {label} (compile + run)", unit="ep") as bar:
            doc = evaluate_policy(scenario, policies[scenario], policy_name=label,
                                  episodes=episodes, seed=seed, chunk=min(CHUNK, episodes),
                                  progress=bar.update)
        if args.train_seed is not None:
            doc["train_seed"] = args.train_seed  # as in `hybridhrl train`'s eval_seed{i}.json
        docs.append(doc)
        m = doc["metrics"]
        rows = [(label, m)]
        if not args.no_paper:
            rows = with_paper(scenario, rows)
        title = (f"{scenario.replace('_', '-')}: {label}, {episodes} test cases, "
                 f"seed {seed}, density {doc['density']:g} veh/km/lane")
        print(format_table(rows, title))
        ttc = m["time_to_cross"]
        print(f"min TTC {m['min_ttc']:.2f} s | mean jerk {m['mean_jerk']:.2f} m/s^3 | "
              f"time to cross {'-' if ttc is None else f'{ttc:.1f} s'} | return "
              f"{m['return']:.2f} | {doc['wall_time_s']:.1f} s wall (incl. compile)\n")
    if out is not None:
        write_result(out, docs[0] if len(docs) == 1 else {"results": docs})
        print(f"wrote {out}")
    return 0
