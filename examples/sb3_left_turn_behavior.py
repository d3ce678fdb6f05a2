"""Train Stable-Baselines3 DQN on the `behavior` level of the left turn; compare with the rule.

The agent picks the option (WAIT / GO) every step; the built-in controller drives. This is the
top layer of HybridHRL trained by an off-the-shelf library through the Gymnasium interface.

    pip install -e '.[gym,sb3]'
    python examples/sb3_left_turn_behavior.py --timesteps 30000 --episodes 100

Prints the success rate of the trained DQN and of the rule baseline on the same episodes
(seeds 10_000 + i, disjoint from the training seeds).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import jax

import hybridhrl  # noqa: F401  (registers the Gymnasium ids)

ENV_ID = "hybridhrl/LeftTurn-v0"
EVAL_SEED0 = 10_000


def success_rate(env, choose, episodes: int) -> float:
    """Fraction of `episodes` (seeded EVAL_SEED0 + i) that end in success under `choose(obs)`."""
    wins = 0
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED0 + i)
        while True:
            obs, _, term, trunc, info = env.step(choose(obs))
            if term or trunc:
                wins += int(info["success"])
                break
    return wins / episodes


def rule_chooser(env):
    """The rule baseline's option, read from the simulator state behind the Gymnasium env."""
    from hybridhrl.agents.rule import RuleThresholds, rule_option

    inner = env.unwrapped
    thresholds = RuleThresholds()
    option_fn = jax.jit(lambda s: rule_option("left_turn", s, inner.params, thresholds))
    return lambda obs: int(option_fn(inner.sim_state))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--timesteps", type=int, default=30_000, help="DQN training steps")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from stable_baselines3 import DQN

    env = gym.make(ENV_ID, action_level="behavior")
    env.reset(seed=args.seed)
    model = DQN("MlpPolicy", env, learning_rate=5e-4, buffer_size=50_000, learning_starts=1_000,
                batch_size=64, gamma=0.99, train_freq=4, target_update_interval=1_000,
                exploration_fraction=0.3, exploration_final_eps=0.02, seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.timesteps)

    eval_env = gym.make(ENV_ID, action_level="behavior")
    dqn = success_rate(eval_env, lambda o: int(model.predict(o, deterministic=True)[0]),
                       args.episodes)
    rule = success_rate(eval_env, rule_chooser(eval_env), args.episodes)
    print(f"left turn, behavior level, {args.episodes} episodes: "
          f"SB3 DQN success {dqn:.1%} vs rule baseline {rule:.1%}")
    return {"dqn_success": dqn, "rule_success": rule}


if __name__ == "__main__":
    main()

