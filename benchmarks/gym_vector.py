"""Gymnasium adapter throughput: the jitted vector env vs a Python loop of single envs.

    python benchmarks/gym_vector.py [--num-envs 1024] [--steps 100] [--repeats 3] [--json]

Both run the same scenario and action level with random actions; the single envs are stepped
one after another in Python (as `gymnasium.vector.SyncVectorEnv` would), the vector env in one
jitted call per step. Reports env steps per second (best of `--repeats` timed runs on each
side, after compilation), the ratio and the load average when it started. On a shared machine,
pin both sides to one core for a like-for-like ratio: `taskset -c 0 python ...`.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

import hybridhrl  # noqa: F401  (registers the ids)


def _timed(run, steps, repeats):
    """(best wall-clock rate, best CPU-time rate) over `repeats` calls of run(), steps/s.

    The CPU-time rate (process time, all threads) does not count time the process waits for
    a core, so it holds up better than the wall clock on a shared machine.
    """
    wall = cpu = 0.0
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run()
        wall = max(wall, steps / (time.perf_counter() - t0))
        cpu = max(cpu, steps / max(time.process_time() - c0, 1e-9))
    return wall, cpu


def vector_rate(env_id, level, num_envs, steps, repeats=1):
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        action_level=level)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    venv.step(_actions(venv.single_action_space, rng, num_envs))  # compile

    def run():
        for _ in range(steps):
            venv.step(_actions(venv.single_action_space, rng, num_envs))

    return _timed(run, num_envs * steps, repeats)


def single_rate(env_id, level, steps, repeats=1):
    env = gym.make(env_id, action_level=level)
    env.reset(seed=0)
    env.action_space.seed(0)
    env.step(env.action_space.sample())  # compile

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()

    return _timed(run, steps, repeats)


def _actions(space, rng, n):
    if isinstance(space, gym.spaces.Box):
        return rng.uniform(-1, 1, size=(n, *space.shape)).astype(np.float32)
    return rng.integers(0, space.n, size=n)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--env-id", default="hybridhrl/LeftTurn-v0")
    ap.add_argument("--action-level", default="continuous")
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--single-steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per side; best counts")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    vec, vec_cpu = vector_rate(args.env_id, args.action_level, args.num_envs, args.steps,
                               args.repeats)
    single, single_cpu = single_rate(args.env_id, args.action_level, args.single_steps,
                                     args.repeats)
    row = {"env_id": args.env_id, "action_level": args.action_level, "num_envs": args.num_envs,
           "vector_steps_per_s": vec, "single_loop_steps_per_s": single, "ratio": vec / single,
           "vector_steps_per_cpu_s": vec_cpu, "single_loop_steps_per_cpu_s": single_cpu,
           "cpu_ratio": vec_cpu / single_cpu, "load_average_1min": load}
    if args.json:
        print(json.dumps(row))
    else:
        print(f"{args.env_id} [{args.action_level}] vector B={args.num_envs}: {vec:,.0f} steps/s; "
              f"single-env loop: {single:,.0f} steps/s; ratio {vec / single:,.0f}x "
              f"(per CPU-second: {vec_cpu:,.0f} vs {single_cpu:,.0f}, "
              f"{vec_cpu / single_cpu:,.0f}x; load {load:.2f})")

if __name__ == "__main__":
    main()
