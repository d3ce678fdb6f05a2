"""Time to evaluate the rule baseline on the 500 test cases of each scenario.

    python benchmarks/eval_rule.py [--episodes 500] [--repeats 3]

Prints the first call (compilation + run) and the best of the warm repeats, per scenario.
"""

from __future__ import annotations

import argparse
import time

import jax

from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.policies import load_policy
from hybridhrl.evaluate.rollout import case_keys, rollout
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=NUM_TEST_CASES)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    keys = case_keys(EVAL_SEED, args.episodes)
    for scenario in ("left_turn", "go_straight"):
        env, params = IntersectionEnv(scenario), default_params(scenario)
        policy = load_policy("rule", scenario)
        t0 = time.perf_counter()
        jax.block_until_ready(rollout(env, policy, params, keys)[0])
        first = time.perf_counter() - t0
        warm = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(rollout(env, policy, params, keys)[0])
            warm.append(time.perf_counter() - t0)
        steps = args.episodes * int(params.max_steps)
        print(f"{scenario:12s} {args.episodes} episodes: first call {first:6.1f} s "
              f"(compile + run), warm {min(warm):5.2f} s = {steps / min(warm):,.0f} env steps/s "
              f"(policy + env, {int(params.max_steps)} steps per episode, done-masked)")


if __name__ == "__main__":
    main()
