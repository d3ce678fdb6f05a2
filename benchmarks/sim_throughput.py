"""Simulator throughput: env steps per second with random actions, after compilation.

One env step = 0.1 s of simulated time, observation and events included, auto-reset on.

    python benchmarks/sim_throughput.py                 # table, both scenarios, B = 1 ... 65536
    python benchmarks/sim_throughput.py --json          # one JSON object per line
    python benchmarks/sim_throughput.py --batch 4096 --steps 200
    python benchmarks/sim_throughput.py --one-thread    # CPU time per step, XLA on one thread

Each row has the wall-clock steps/s, the CPU time of the process per batched step, the state
bytes per scene, the peak resident memory so far and the load average. `--one-thread` sets
XLA_FLAGS before JAX starts (refused when XLA_FLAGS is already set).

When highway-env is installed, the same run measures its `intersection-v0` (one env, a Python
loop, as it is meant to be used) and prints the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
BATCHES = [1, 256, 4096, 65536]


def default_steps(batch: int) -> int:
    """Steps per timed run: about a million env steps, between 20 and 1000."""
    return max(20, min(1000, (1 << 20) // batch))


def measure_highway_env(steps: int = 300) -> dict | None:
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401
    except ImportError:
        return None
    env = gym.make("intersection-v0")
    env.reset(seed=0)
    t0 = time.perf_counter()
    done_steps = 0
    while done_steps < steps:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done_steps += 1
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    # highway-env's default policy frequency is 1 Hz with 15 Hz simulation; report env steps
    # and the simulated seconds so that the ratio is per simulated 0.1 s as well.
    freq = env.unwrapped.config["policy_frequency"]
    return {"scenario": "highway-env intersection-v0", "batch": 1, "steps": steps,
            "steps_per_s": steps / dt, "sim_seconds_per_s": steps / freq / dt}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", choices=["left_turn", "go_straight", "both"], default="both")
    ap.add_argument("--batch", type=int, nargs="+", default=BATCHES)
    ap.add_argument("--steps", type=int, default=None,
                    help="steps per timed run (default: about 2^20 / batch, 20 to 1000)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs, the fastest counts")
    ap.add_argument("--one-thread", action="store_true",
                    help="XLA on one thread: the CPU time per step that load changes least")
    ap.add_argument("--json", action="store_true", help="print one JSON object per line")
    args = ap.parse_args(argv)
    flags = ONE_THREAD if args.one_thread else None
    if flags:
        if os.environ.get("XLA_FLAGS"):
            sys.exit("sim_throughput.py: error: --one-thread sets XLA_FLAGS; unset it")
        os.environ["XLA_FLAGS"] = flags  # read when JAX starts its backend, below
    # The measurement lives in the package, shared with `hybridhrl bench` and the demo.
    from hybridhrl.evaluate.throughput import measure

    scenarios = ["left_turn", "go_straight"] if args.scenario == "both" else [args.scenario]
    rows = []
    for sc in scenarios:
        for b in args.batch:
            row = measure(sc, b, args.steps or default_steps(b), args.repeats)
            row["xla_flags"] = flags or ""
            rows.append(row)
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(f"{sc:12s} batch {b:6d}: {row['steps_per_s']:12,.0f} steps/s, "
                      f"{row['cpu_ms_per_step']:8.2f} ms CPU per step, "
                      f"{row['state_bytes_per_scene']} B state per scene, peak "
                      f"{row['peak_rss_mib']:,.0f} MiB (compile {row['compile_s']:.1f} s, "
                      f"load {row['load_avg']:.1f})", flush=True)
    hw = measure_highway_env()
    if hw is not None:
        best = max(r["steps_per_s"] for r in rows)
        # Per simulated second: ours steps 0.1 s per step.
        ratio = best * 0.1 / hw["sim_seconds_per_s"]
        hw["ratio_sim_time"] = ratio
        if args.json:
            print(json.dumps(hw))
        else:
            print(f"highway-env intersection-v0: {hw['steps_per_s']:,.1f} steps/s "
                  f"({hw['sim_seconds_per_s']:.1f} simulated s/s); hybridhrl is {ratio:,.0f}x "
                  "faster in simulated time")
    elif not args.json:
        print("(highway-env not installed: pip install highway-env to compare)")


if __name__ == "__main__":
    main()
