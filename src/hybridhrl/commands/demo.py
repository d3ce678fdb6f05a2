"""`hybridhrl demo`: a scripted episode of each scenario to GIF, and the simulator throughput.

The scripted driver is rule-free (pure pursuit along its route, moderate speed, full brake at
a small time-to-collision); it shows the world, it is not a baseline and need not succeed.
"""

from __future__ import annotations

from hybridhrl.commands import (
    add_scenario_argument,
    check_output_dir,
    float_in,
    int_in,
    make_dir,
    progress,
    scenarios_of,
    seed_type,
)

DEFAULT_BENCH_BATCH = 1024
DEFAULT_BENCH_STEPS = 100
MAX_EPISODE_STEPS = 100_000  # frames are kept in memory
MAX_BATCH = 1 << 20


def add_arguments(parser):
    parser.add_argument("--out", default="demo", metavar="DIR",
                        help="folder for <scenario>.gif (default: demo)")
    add_scenario_argument(parser, allow_both=True, default="both")
    parser.add_argument("--seed", type=seed_type(), default=0,
                        help="episode seed, 0 to 2**31-1 (default: 0)")
    parser.add_argument("--steps", type=int_in(1, MAX_EPISODE_STEPS), default=None,
                        help="episode length limit in steps (default: the scenario's max_steps)")
    parser.add_argument("--fps", type=float_in(0.0, 100.0), default=10.0,
                        help="GIF frame rate (default: 10, real time at dt = 0.1 s)")
    parser.add_argument("--bench-batch", type=int_in(1, MAX_BATCH), default=DEFAULT_BENCH_BATCH,
                        metavar="B", help=f"scenes per batch for the throughput measurement "
                        f"(default: {DEFAULT_BENCH_BATCH})")
    parser.add_argument("--bench-steps", type=int_in(1, 10**6), default=DEFAULT_BENCH_STEPS,
                        metavar="N", help=f"steps per timed run (default: {DEFAULT_BENCH_STEPS})")
    parser.add_argument("--no-bench", action="store_true", help="skip the throughput measurement")


def run(args) -> int:
    out = check_output_dir(args.out)
    scenarios = scenarios_of(args.scenario)
    make_dir(out)

    import jax

    from hybridhrl.agents.scripted import ScriptedDriver
    from hybridhrl.env import IntersectionEnv
    from hybridhrl.env.render import option_caption, render_episode, rollout_frames
    from hybridhrl.evaluate.throughput import format_row, measure

    for scenario in scenarios:
        env = IntersectionEnv(scenario)
        params = env.default_params
        max_steps = int(params.max_steps) if args.steps is None else args.steps
        policy = ScriptedDriver(scenario)
        label = scenario.replace("_", "-")
        with progress(max_steps, f"{label} episode") as bar:
            frames, outcome = rollout_frames(
                env, params, jax.random.PRNGKey(args.seed), policy, max_steps,
                caption_fn=option_caption(scenario), progress=bar.update, return_outcome=True)
        path = render_episode(frames, out / f"{label}.gif", fps=args.fps)
        print(f"{label:12s} {len(frames) - 1:4d} steps, outcome {outcome:9s} -> {path}",
              flush=True)

    if not args.no_bench:
        print(f"simulator throughput (random actions, batch {args.bench_batch}, after "
              f"compilation; `hybridhrl bench` for the full table):", flush=True)
        for scenario in scenarios:
            print("  " + format_row(measure(scenario, args.bench_batch, args.bench_steps,
                                            repeats=2)), flush=True)
    return 0
