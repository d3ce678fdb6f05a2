"""`hybridhrl bench`: simulator throughput, env steps/s with random actions after compiling.

One env step advances one scene by 0.1 s with observation and events, auto-reset on.
benchmarks/sim_throughput.py is the full benchmark (it also compares with highway-env).
"""

from __future__ import annotations

import sys

from hybridhrl.commands import add_scenario_argument, int_in, progress, scenarios_of

MAX_BATCH = 1 << 20


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=True, default="both")
    parser.add_argument("--batch", type=int_in(1, MAX_BATCH), nargs="+",
                        default=[1, 256, 4096], metavar="B",
                        help=f"batch sizes, 1 to {MAX_BATCH} (default: 1 256 4096)")
    parser.add_argument("--steps", type=int_in(1, 10**6), default=200,
                        help="steps per timed run (default: 200; at least 1000 at batch 1)")
    parser.add_argument("--repeats", type=int_in(1, 100), default=3,
                        help="timed runs per setting, best is reported (default: 3)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")


def run(args) -> int:
    import json

    from hybridhrl.evaluate.throughput import format_row, measure

    settings = [(s, b) for s in scenarios_of(args.scenario) for b in args.batch]
    with progress(len(settings), "bench", unit="setting") as bar:
        for scenario, batch in settings:
            steps = args.steps if batch > 1 else max(args.steps, 1000)
            row = measure(scenario, batch, steps, repeats=args.repeats)
            bar.write(json.dumps(row) if args.json else format_row(row), file=sys.stdout)
            bar.update(1)
    return 0
