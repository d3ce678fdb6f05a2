"""`hybridhrl train`: train an agent on a scenario, many seeds at once.

    hybridhrl train --scenario left_turn --agent hybrid2 --preset quick --seeds 3 --out runs/lt

Leaves in --out: state.ckpt (resume with --resume), policy.ckpt (for `hybridhrl evaluate
--policy`), curves.csv, eval.json / eval_seed{i}.json (500 test cases), summary.json, and
with --tensorboard the curves as TensorBoard events in tensorboard/seed{i}/.
"""

from __future__ import annotations

import argparse
import json
import sys

from hybridhrl.agents.names import AGENTS
from hybridhrl.train.config import EXPLORATION_READINGS, PRESETS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="left_turn",
                   help="left_turn or go_straight (dashes accepted)")
    p.add_argument("--agent", default="hybrid2", help=f"one of {', '.join(AGENTS)}")
    p.add_argument("--preset", default="quick",
                   help=f"{', '.join(PRESETS)} or a path to a JSON config")
    p.add_argument("--seeds", type=int, default=None, help="number of seeds trained side by side")
    p.add_argument("--seed", type=int, default=None,
                   help="root seed of the run (default: hybridhrl.evaluate.seeds.train_seed(0))")
    p.add_argument("--out", default=None, help="output folder (checkpoints, curves, evaluation)")
    p.add_argument("--resume", action="store_true",
                   help="continue from --out/state.ckpt (an interrupted run; with a larger "
                        "--steps, a finished run trains on)")
    p.add_argument("--steps", type=int, default=None, help="override total_steps (per env)")
    p.add_argument("--reading", default=None, choices=EXPLORATION_READINGS,
                   help="reading of epsilon in the heuristic exploration")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=JSON",
                   help="override a config field, e.g. --set num_envs=32 "
                        "--set exploration.eta=0.95 (repeatable)")
    p.add_argument("--no-eval", action="store_true", help="skip the final 500-case evaluation")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--tensorboard", action="store_true",
                   help="also log the curves for TensorBoard in --out/tensorboard "
                        "(needs tensorboardX: pip install 'hybridhrl[tensorboard]')")


def parse_overrides(items: list[str]) -> dict:
    """'a.b=1' strings -> nested dict; values are JSON (bare words are strings)."""
    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r} must look like FIELD=VALUE")
        name, raw = item.split("=", 1)
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = out
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def build_config(args):
    from hybridhrl.train.config import load_preset

    if args.agent not in AGENTS:
        raise ValueError(f"--agent = {args.agent!r} is not allowed; choose one of {list(AGENTS)}")
    over = parse_overrides(args.set)
    if args.seeds is not None:
        over["num_seeds"] = args.seeds
    if args.steps is not None:
        over["total_steps"] = args.steps
    if args.reading is not None:
        over.setdefault("exploration", {})["reading"] = args.reading
    return load_preset(args.preset, scenario=args.scenario, agent=args.agent, **over)


def run(args) -> int:
    from hybridhrl.agents.checkpoint import CheckpointError
    from hybridhrl.evaluate.seeds import train_seed
    from hybridhrl.train.logs import TensorBoardUnavailable

    try:
        config = build_config(args)
        if args.seeds is not None and args.seeds < 1:
            raise ValueError(f"--seeds = {args.seeds} must be >= 1")
        if args.tensorboard and not args.out:
            raise ValueError("--tensorboard needs --out (the events go to OUT/tensorboard)")
    except (ValueError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from hybridhrl.train.driver import run_training

    seed = train_seed(0) if args.seed is None else args.seed
    tb_dir = f"{args.out}/tensorboard" if args.tensorboard else None
    try:
        summary = run_training(config, args.out, seed=seed, resume=args.resume,
                               progress=not args.no_progress, final_eval=not args.no_eval,
                               tensorboard_dir=tb_dir)
    except (CheckpointError, TensorBoardUnavailable) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"trained {config.agent} on {config.scenario}: {config.num_seeds} seed(s), "
          f"{summary['env_steps_per_seed']} env steps per seed, {summary['wall_s']:.1f} s")
    if summary.get("final_eval"):
        print("  " + _metrics_line(summary["final_eval"]))
    if summary.get("final_eval_ensemble"):
        print(f"  ensembles of {config.ensemble_size} seeds: "
              + _metrics_line(summary["final_eval_ensemble"]))
    if args.out:
        print(f"  results in {args.out}")
    return 0


def _metrics_line(fe: dict) -> str:
    """'success 0.923±0.011  collision ...' from an aggregate over seeds (or ensembles)."""
    keys = ("success", "collision", "off_road", "timeout", "behavior_reward",
            "throttle_reward", "steering_reward", "steps")
    return "  ".join(f"{k} {fe[k]['mean']:.3f}±{fe[k]['std']:.3f}" for k in keys if k in fe)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="hybridhrl train", description=__doc__.splitlines()[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
