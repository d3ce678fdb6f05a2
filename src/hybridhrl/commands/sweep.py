"""`hybridhrl sweep`: rule success (and the other rates) against traffic density.

    hybridhrl sweep --scenario left-turn --densities 5,10,15 [--tune] [--oracle] [--out F.json]

For each density the thresholds are re-tuned on the tuning seeds (`--tune`, the calibration
protocol) or kept at the presets, then the rule is evaluated on the test cases; `--oracle`
adds the measured flow per lane and the solvability oracle on the same cases (the calibration
table). Prints a table; `--out` writes {scenario, policy, seed, episodes, rows: [{density,
thresholds, metrics[, tuning_metrics][, flow, oracle]}]}.
"""

from __future__ import annotations

from hybridhrl.commands import (
    EPISODES_MAX,
    UserError,
    add_cases_arguments,
    add_scenario_argument,
    check_density,
    check_output_file,
    densities_type,
    int_in,
    progress,
)


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=False, default=None, required=True)
    parser.add_argument("--densities", type=densities_type(), nargs="+", required=True,
                        metavar="D", help="densities [veh/km/lane], comma- or space-separated")
    parser.add_argument("--tune", action="store_true",
                        help="re-tune the thresholds at each density on the tuning seeds")
    parser.add_argument("--oracle", action="store_true",
                        help="also measure the flow and run the solvability oracle at each "
                        "density (the calibration table; minutes per density)")
    add_cases_arguments(parser)  # at every density
    parser.add_argument("--tune-episodes", type=int_in(1, EPISODES_MAX), default=None,
                        metavar="N", help="with --tune: tuning cases per density (default: 500)")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="write the rows as JSON (.json)")


def run(args) -> int:
    from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES

    name = args.scenario.replace("-", "_")
    densities = [d for group in args.densities for d in group]
    if args.tune_episodes is not None and not args.tune:
        raise UserError("--tune-episodes needs --tune")
    for d in densities:
        check_density(name, d)
    out = None if args.out is None else check_output_file(args.out, (".json",))

    from hybridhrl._io import atomic_write_json
    from hybridhrl.evaluate.sweep import (
        density_sweep,
        format_sweep,
        sweep_document,
        sweep_rollouts,
    )

    episodes = NUM_TEST_CASES if args.episodes is None else args.episodes
    seed = EVAL_SEED if args.seed is None else args.seed
    tune_episodes = NUM_TEST_CASES if args.tune_episodes is None else args.tune_episodes
    total = sweep_rollouts(name, len(densities), args.tune, args.oracle)
    with progress(total, f"sweep {args.scenario}", unit="rollout") as bar:
        rows = density_sweep(name, densities, retune=args.tune, oracle=args.oracle,
                             episodes=episodes, seed=seed, tune_episodes=tune_episodes,
                             progress=bar.update)
    print(format_sweep(rows))
    if out is not None:
        atomic_write_json(out, sweep_document(name, rows, episodes=episodes, seed=seed))
        print(f"wrote {out}")
    return 0
