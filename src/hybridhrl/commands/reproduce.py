"""`hybridhrl reproduce`: the paper's tables and figures in one folder.

    hybridhrl reproduce [--preset smoke|quick|paper] [--seeds N] [--out DIR] [--episodes N]
                        [--scenario left-turn|go-straight|both] [--methods M,M,...]
                        [--jobs N] [--backend local|ray] [--address HOST:PORT]

Trains what is missing of the plan (rule, 2-layer, 3-layer, flat DDQN, the 2-layer agent
without heuristic exploration and with Algorithm 2's other reading, on both scenarios),
evaluates every run on the test cases and writes DIR/report.md with Tables I and II (95 %
bootstrap intervals over seeds, the paper's rows beside ours), sample efficiency, the figures
and episode GIFs. Rerun the same command to continue an interrupted
reproduction; finished runs are reused. `--scenario` and `--methods` reproduce part of the plan
(one table, some rows) into the same kind of folder; a later call with the whole plan reuses
what that part trained. The local backend runs `--jobs` runs at once, each in
its own process (default: one per CPU). With `--backend ray` each run to do is one Ray task
(one CPU) on a local Ray instance, or on the cluster at `--address` (hybridhrl installed on
every node, DIR on a filesystem they share); the results are the same as the local backend's.
"""

from __future__ import annotations

import contextlib
import sys
import time

from hybridhrl.commands import (
    EPISODES_MAX,
    UserError,
    add_scenario_argument,
    check_output_dir,
    int_in,
    progress,
    scenarios_of,
)
from hybridhrl.report.plan import METHODS

PRESETS = ("smoke", "quick", "paper")  # kept equal to report.plan.PRESETS by a test


def add_arguments(parser):
    parser.add_argument("--preset", choices=PRESETS, default="quick",
                        help="training preset of every learned run (default: quick)")
    parser.add_argument("--seeds", type=int_in(1, 64), default=None, metavar="N",
                        help="seeds per learned method (default: smoke 2, quick 5, paper 10)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="reproduction folder (default: reproduce-PRESET)")
    parser.add_argument("--episodes", type=int_in(1, EPISODES_MAX), default=None,
                        help="test cases per evaluation (default: 500, the paper's)")
    add_scenario_argument(parser, allow_both=True, default="both")
    parser.add_argument("--methods", default=None, metavar="M,M,...",
                        help="methods of the plan to run, comma-separated, among "
                             f"{','.join(METHODS)} (default: all; smoke: all but "
                             "lookahead and ppo)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="where the runs execute: on this machine, or one Ray task each "
                             "(needs hybridhrl[ray]; default: local)")
    parser.add_argument("--jobs", type=int_in(1, 256), default=None, metavar="N",
                        help="with --backend local: runs at once, each in its own process "
                             "(default: one per CPU; 1: one after another in this process)")
    parser.add_argument("--address", default=None, metavar="HOST:PORT",
                        help="with --backend ray: the cluster's head node (default: start a "
                             "local Ray instance on this machine's CPUs)")


def run_clock(seconds: float) -> str:
    """'1:02:03' (hours, minutes, seconds)."""
    m, sec = divmod(int(round(seconds)), 60)
    return f"{m // 60}:{m % 60:02d}:{sec:02d}"


def run(args) -> int:
    from hybridhrl.evaluate.seeds import NUM_TEST_CASES
    from hybridhrl.report.backend import default_jobs, processes, ray_backend
    from hybridhrl.report.plan import make_plan
    from hybridhrl.report.reproduce import check_folder, manifest, reproduce

    if args.address is not None and args.backend != "ray":
        raise UserError("--address needs --backend ray")
    if args.jobs is not None and args.backend != "local":
        raise UserError("--jobs is for --backend local (Ray gives each run one CPU)")
    out = check_output_dir(args.out or f"reproduce-{args.preset}", what="--out folder")
    episodes = NUM_TEST_CASES if args.episodes is None else args.episodes
    scenarios = tuple(scenarios_of(args.scenario))
    methods = None if args.methods is None else tuple(
        m.strip() for m in args.methods.split(",") if m.strip())
    try:
        plan = make_plan(args.preset, args.seeds, scenarios, methods)
    except ValueError as err:
        raise UserError(str(err).replace("method = ", "--methods: ", 1)) from None
    if not plan:
        raise UserError("--methods names no method")
    try:
        check_folder(out, manifest(args.preset, plan[0].seeds, episodes))
    except ValueError as err:
        raise UserError(str(err)) from None
    # Connect (a refused --address is reported here) before anything is written.
    runner = (ray_backend(args.address) if args.backend == "ray"
              else contextlib.nullcontext(processes(args.jobs or default_jobs())))
    t0, finished = time.perf_counter(), []
    with runner as backend, progress(len(plan), f"reproduce {args.preset}", unit="run") as bar:
        def told(run, trained):
            what = f"{run.scenario}/{run.method} {'done' if trained else 'reused'}"
            finished.append(run)
            bar.set_postfix_str(what)
            bar.update(1)
            # A line per run as well: a reproduction takes hours and is often logged to a
            # file, where the bar is hidden (and counts nothing).
            bar.write(f"[{len(finished)}/{len(plan)}] {what}, "
                      f"{run_clock(time.perf_counter() - t0)} elapsed", file=sys.stderr)

        report = reproduce(args.preset, out, seeds=args.seeds, episodes=episodes,
                           scenarios=scenarios, methods=methods, progress=told,
                           backend=backend)
    print(f"wrote {report}")
    return 0
