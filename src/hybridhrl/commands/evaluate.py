"""`hybridhrl evaluate`: a policy on a scenario's fixed test cases, in the paper's table layout.

    hybridhrl evaluate --scenario left-turn --policy rule [--episodes N] [--seed S] [--out FILE]
    hybridhrl evaluate --policy RUN_DIR/policy.ckpt [--train-seed I | --ensemble]
    hybridhrl evaluate --policy RUN_DIR --layers behavior|action   # one layer + the rule's
    hybridhrl evaluate --backend sumo --scenario left-turn --policy rule [--sumo-model idm]

The test cases come from the fixed evaluation seed (`hybridhrl.evaluate.seeds.EVAL_SEED`,
disjoint from tuning and training seeds); `--out` writes the result JSON whose top-level keys
`scenario`, `policy`, `episodes`, `seed`, `metrics` are stable (see `evaluate.harness`).
`--backend sumo` runs the same cases in SUMO's traffic (`hybridhrl.sumo`, the `sumo` extra)
and adds `backend`, `sumo_model` and SUMO's own counts (`sumo`) to the JSON.
"""

from __future__ import annotations

from hybridhrl.agents.names import PAIRED_LAYERS, policy_choices
from hybridhrl.commands import (
    UserError,
    add_cases_arguments,
    add_scenario_argument,
    check_output_file,
    check_policy,
    choice_type,
    int_in,
    policy_scenarios,
    progress,
)

CHUNK = 100  # episodes per compiled call (drives the progress bar)
BACKENDS = ("jax", "sumo")
SUMO_MODELS = ("krauss", "idm")


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=True, default="both")
    parser.add_argument("--policy", default="rule", metavar="NAME",
                        help=f"policy: {policy_choices('rule')}, or a checkpoint "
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
    parser.add_argument("--layers", type=choice_type(PAIRED_LAYERS, "layers"), default=None,
                        help="a HybridHRL checkpoint: evaluate one of its layers paired with "
                        "the rule's other one: behavior (its options, driven by the options' "
                        "own controllers) or action (the rule's options, driven by its action "
                        "layers); default: the whole agent")
    parser.add_argument("--no-paper", action="store_true",
                        help="do not print the paper's rows beside ours")
    parser.add_argument("--backend", type=choice_type(BACKENDS, "backend"), default="jax",
                        help="jax: our simulator (default); sumo: the same cases in SUMO "
                        "traffic (needs pip install 'hybridhrl[sumo]')")
    parser.add_argument("--sumo-model", type=choice_type(SUMO_MODELS, "SUMO model"),
                        default=None, help="with --backend sumo: SUMO's car-following model "
                        "of the traffic, krauss (default) or idm")


def check_backend(args) -> None:
    """UserError for --sumo-model without --backend sumo, or SUMO not installed."""
    if args.backend != "sumo":
        if args.sumo_model is not None:
            raise UserError("--sumo-model needs --backend sumo")
        return
    from hybridhrl.sumo import INSTALL_HINT, available

    if not available():
        raise UserError(f"--backend sumo needs SUMO, which is not installed: {INSTALL_HINT}")


def pair_layers(policy, layers: str, given: str):
    """`policy`'s layer `layers` paired with the rule's other (`agents.layers`); UserError for
    a policy without a behavior layer over action layers."""
    from hybridhrl.agents.layers import pair_with_rule

    try:
        return pair_with_rule(policy, layers)
    except ValueError as err:
        raise UserError(f"--layers {layers}: --policy {given} has no behavior layer over "
                        "action layers (a hybrid2 or hybrid3 checkpoint has)") from err


def _run_one(args, scenario, policy, label, episodes, seed, bar):
    """The result document of one scenario on the chosen backend."""
    if args.backend == "jax":
        from hybridhrl.evaluate.harness import evaluate_policy

        return evaluate_policy(scenario, policy, policy_name=label, episodes=episodes,
                               seed=seed, chunk=min(CHUNK, episodes), progress=bar.update)
    from hybridhrl.sumo import SumoError, SumoUnavailable
    from hybridhrl.sumo.rollout import evaluate_sumo

    try:
        return evaluate_sumo(scenario, policy, policy_name=label, episodes=episodes,
                             seed=seed, model=args.sumo_model or "krauss",
                             progress=bar.update)
    except (SumoError, SumoUnavailable) as e:
        raise UserError(str(e)) from None


def run(args) -> int:
    out = None if args.out is None else check_output_file(args.out, (".json",))
    check_backend(args)
    scenarios = policy_scenarios(args.policy, args.scenario)  # a checkpoint knows its scenario
    policies = {s: check_policy(args.policy, s, ensemble=args.ensemble,
                                train_seed=args.train_seed) for s in scenarios}
    if args.layers is not None:
        policies = {s: pair_layers(p, args.layers, args.policy) for s, p in policies.items()}
    if args.backend == "sumo" and any(getattr(p, "samples_world", False)
                                      for p in policies.values()):
        raise UserError(f"--policy {args.policy} samples futures of the JAX world, which "
                        "SUMO's traffic cannot give; evaluate it with --backend jax")

    from hybridhrl.evaluate.harness import enable_compilation_cache, write_result
    from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
    from hybridhrl.evaluate.tables import comfort_line, format_table, with_paper

    enable_compilation_cache()  # every check passed: only now is anything written
    episodes = NUM_TEST_CASES if args.episodes is None else args.episodes
    seed = EVAL_SEED if args.seed is None else args.seed
    label = args.policy
    if args.ensemble:
        label = f"{args.policy} (ensemble)"
    elif args.train_seed is not None:
        label = f"{args.policy} (seed {args.train_seed})"
    if args.layers is not None:
        label = f"{label} [{args.layers} layer + rule]"
    docs = []
    for scenario in scenarios:
        where = "" if args.backend == "jax" else f" in SUMO ({args.sumo_model or 'krauss'})"
        with progress(episodes, f"{scenario} {label}{where} (compile + run)", unit="ep") as bar:
            doc = _run_one(args, scenario, policies[scenario], label, episodes, seed, bar)
        if args.train_seed is not None:
            doc["train_seed"] = args.train_seed  # as in `hybridhrl train`'s eval_seed{i}.json
        docs.append(doc)
        m = doc["metrics"]
        rows = [(label, m)]
        if not args.no_paper:
            rows = with_paper(scenario, rows)
        title = (f"{scenario.replace('_', '-')}{where}: {label}, {episodes} test cases, "
                 f"seed {seed}, density {doc['density']:g} veh/km/lane")
        print(format_table(rows, title))
        ttc = m["time_to_cross"]
        print(f"min TTC {m['min_ttc']:.2f} s | mean jerk {m['mean_jerk']:.2f} m/s^3 | "
              f"time to cross {'-' if ttc is None else f'{ttc:.1f} s'} | return "
              f"{m['return']:.2f} | {doc['wall_time_s']:.1f} s wall (incl. compile)")
        print((comfort_line(m) or "") + "\n")
    if out is not None:
        write_result(out, docs[0] if len(docs) == 1 else {"results": docs})
        print(f"wrote {out}")
    return 0
