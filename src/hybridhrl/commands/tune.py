"""`hybridhrl tune`: grid-search the rule thresholds on the tuning seeds; write a rule preset.

    hybridhrl tune --scenario left-turn --out src/hybridhrl/configs/rule_left_turn.json

The thresholds maximize the mean return over `--episodes` cases of the tuning seed
(`hybridhrl.evaluate.seeds.TUNE_SEED`; the test seed is refused, it would leak the test
cases). The preset records the `hybridhrl tune` command line that reproduces it.
"""

from __future__ import annotations

from hybridhrl.commands import (
    UserError,
    add_cases_arguments,
    add_scenario_argument,
    check_density,
    check_output_file,
    density_type,
    int_in,
    progress,
)


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=False, default=None, required=True)
    add_cases_arguments(parser, what="tuning cases", seed_default="the tuning seed")
    parser.add_argument("--density", type=density_type(), default=None, metavar="VEH_PER_KM",
                        help="traffic density [veh/km/lane] (default: the scenario's calibrated "
                        "one)")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="write the preset (.json), e.g. "
                        "src/hybridhrl/configs/rule_left_turn.json")
    parser.add_argument("--top", type=int_in(0, 1000), default=5, metavar="N",
                        help="print the N best settings (default: 5)")


def run(args) -> int:
    from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES, TUNE_SEED

    name = args.scenario.replace("-", "_")
    seed = TUNE_SEED if args.seed is None else args.seed
    if seed == EVAL_SEED:
        raise UserError(f"--seed {seed} is the test seed; tuning on it would leak the test "
                        f"cases (default: the tuning seed {TUNE_SEED})")
    episodes = NUM_TEST_CASES if args.episodes is None else args.episodes
    params = check_density(name, args.density)
    out = None if args.out is None else check_output_file(args.out, (".json",))

    from hybridhrl.agents.rule import thresholds_dict
    from hybridhrl.evaluate.tune import GRIDS, grid_points, tune, write_preset

    grid = GRIDS[name]
    with progress(len(grid_points(grid)), f"tune {args.scenario}", unit="setting") as bar:
        best, metrics, results = tune(name, params, episodes=episodes, seed=seed, grid=grid,
                                      progress=bar.update)
    for point, m in sorted(results, key=lambda r: -r[1]["return"])[:args.top]:
        print(point, {k: round(m[k], 3) for k in ("return", "success", "collision", "timeout")})
    print("best:", thresholds_dict(best, name))
    if out is not None:
        write_preset(out, name, best, metrics, episodes=episodes, seed=seed,
                     density=float(params.scene.density), grid=grid)
        print(f"wrote {out}")
    return 0
