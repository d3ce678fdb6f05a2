"""`hybridhrl bench`: simulator throughput, env steps/s with random actions after compiling.

One env step advances one scene by 0.1 s with observation and events, auto-reset on.
benchmarks/sim_throughput.py is the full benchmark (it also compares with highway-env).
"""

from __future__ import annotations

from hybridhrl.commands import add_scenario_argument, int_at_least, scenarios_of


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=True, default="both")
    parser.add_argument("--batch", type=int_at_least(1), nargs="+", default=[1, 256, 4096],
                        metavar="B", help="batch sizes (default: 1 256 4096)")
    parser.add_argument("--steps", type=int_at_least(1), default=200,
                        help="steps per timed run (default: 200; at least 1000 at batch 1)")
    parser.add_argument("--repeats", type=int_at_least(1), default=3,
                        help="timed runs per setting, best is reported (default: 3)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")


def run(args) -> int:
    import json

    from tqdm.auto import tqdm

    from hybridhrl.evaluate.throughput import format_row, measure

    settings = [(s, b) for s in scenarios_of(args.scenario) for b in args.batch]
    for scenario, batch in tqdm(settings, desc="bench", leave=False, disable=None):
        steps = args.steps if batch > 1 else max(args.steps, 1000)
        row = measure(scenario, batch, steps, repeats=args.repeats)
        tqdm.write(json.dumps(row) if args.json else format_row(row))
    return 0
