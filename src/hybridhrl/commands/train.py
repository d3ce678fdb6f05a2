"""`hybridhrl train`: train an agent on a scenario, many seeds at once.

    hybridhrl train --scenario left-turn --agent hybrid2 --preset quick --seeds 3 --out runs/lt

Leaves in --out: state.ckpt (resume with --resume), policy.ckpt (for `hybridhrl evaluate
--policy`), curves.csv, eval.json / eval_seed{i}.json (500 test cases), summary.json, and
with --tensorboard the curves as TensorBoard events in tensorboard/seed{i}/.
The closing summary leads with the final evaluation's success, forced brake, safe success
and comfortable (nuPlan's comfort bounds), mean ± std over the seeds, then the other columns;
where the run validated, each seed's best validation safe success (its chunk) and its last.

Everything is checked before anything is compiled or written: the config (every --set value,
nested ones included), --out (a folder that already holds a run is refused unless --resume;
--resume continues from its state.ckpt, whose header must be intact and written for the same
config, and starts afresh where the folder holds no run yet, so that the same command line
can be rerun after an interruption), and --tensorboard (needs --out and tensorboardX).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hybridhrl.agents.names import AGENTS, DISTILL_AGENT, PEER_AGENTS
from hybridhrl.commands import (
    UserError,
    add_scenario_argument,
    check_output_dir,
    choice_type,
    int_in,
    make_dir,
    seed_type,
)
from hybridhrl.train.names import EXPLORATION_READINGS, PRESETS

# The files a run leaves in --out: their presence marks a folder as holding a run.
RUN_FILES = ("state.ckpt", "policy.ckpt", "best.ckpt", "curves.csv", "summary.json",
             "eval.json")
# Config fields that have their own option (a --set of them would be ignored or conflict).
OWN_OPTIONS = {"scenario": "--scenario", "agent": "--agent", "num_seeds": "--seeds",
               "total_steps": "--steps", "exploration.reading": "--reading"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_argument(p, allow_both=False, default="left-turn")
    p.add_argument("--agent", default="hybrid2",
                   type=choice_type((*AGENTS, *PEER_AGENTS, DISTILL_AGENT), "agent"),
                   metavar="AGENT",
                   help=f"one of {', '.join(AGENTS)}, or a peer learner ({', '.join(PEER_AGENTS)}"
                   "): rejax's PPO or PQN on the behavior level (needs hybridhrl[rl]; --preset "
                   "smoke, quick or paper, --steps are env steps per seed, --set fields of "
                   "hybridhrl.train.ppo.PPOConfig or train.pqn.PQNConfig), or distill: the "
                   "look-ahead's left-turn decision learned into the observation by DAgger "
                   "(--preset smoke, quick or paper, --set fields of "
                   "hybridhrl.train.distill.DistillConfig) (default: hybrid2)")
    p.add_argument("--preset", default="quick",
                   help=f"{', '.join(PRESETS)} or a path to a JSON config (default: quick)")
    p.add_argument("--seeds", type=int_in(1, 1024), default=None,
                   help="number of seeds trained side by side (the config's num_seeds)")
    p.add_argument("--seed", type=seed_type(), default=None,
                   help="root seed of the run (default: hybridhrl.evaluate.seeds.train_seed(0))")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (checkpoints, curves, evaluation); refused when it "
                        "already holds a run, unless --resume")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its state.ckpt (an interrupted run; "
                        "with a larger --steps, a finished run trains on); starts afresh when "
                        "--out holds no run yet")
    p.add_argument("--steps", type=int_in(1, 10**9), default=None,
                   help="total env steps per env (the config's total_steps)")
    p.add_argument("--reading", default=None, type=choice_type(EXPLORATION_READINGS, "reading"),
                   metavar="{" + ",".join(EXPLORATION_READINGS) + "}",
                   help="reading of epsilon in the heuristic exploration")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=JSON",
                   help="override a config field, e.g. --set num_envs=32 "
                        "--set exploration.eta=0.95 --set 'env_overrides={\"density\": 30}' "
                        "(repeatable; values are JSON, bare words are strings)")
    p.add_argument("--no-eval", action="store_true", help="skip the final 500-case evaluation")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--tensorboard", action="store_true",
                   help="also log the curves for TensorBoard in --out/tensorboard "
                        "(needs tensorboardX: pip install 'hybridhrl[tensorboard]')")


def parse_overrides(items: list[str]) -> dict:
    """'a.b=1' strings -> nested dict; values are JSON (bare words are strings).

    Raises UserError for an item without '=', an empty field name or part, and a field set
    both as a value and as a group (`--set network=5 --set network.hidden=[8]`)."""
    out: dict = {}
    for item in items:
        name, eq, raw = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise UserError(f"--set {item!r} must look like FIELD=VALUE, e.g. --set num_envs=32")
        parts = name.split(".")
        if any(not part.strip() for part in parts):
            raise UserError(f"--set {item!r}: field name {name!r} has an empty part")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = out
        for depth, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise UserError(f"--set {item!r} conflicts with --set "
                                f"{'.'.join(parts[:depth + 1])}={json.dumps(node)}")
        if isinstance(node.get(parts[-1]), dict) and not isinstance(value, dict):
            raise UserError(f"--set {item!r} conflicts with the --set {name}.<field> given "
                            "before it")
        node[parts[-1]] = value
    return out


def _own_option_conflicts(over: dict, args) -> None:
    """UserError for a --set of a field that has its own option."""
    for field, option in OWN_OPTIONS.items():
        group, _, leaf = field.rpartition(".")
        node = over.get(group, {}) if group else over
        if isinstance(node, dict) and leaf in node:
            if option in ("--scenario", "--agent"):
                raise UserError(f"--set {field}: use {option} instead")
            if getattr(args, option[2:]) is not None:
                raise UserError(f"--set {field} and {option} both given; give one of them")


def build_config(args):
    """The TrainConfig the arguments ask for (ValueError / UserError naming the field)."""
    from hybridhrl.train.config import load_preset

    over = parse_overrides(args.set)
    _own_option_conflicts(over, args)
    if args.seeds is not None:
        over["num_seeds"] = args.seeds
    if args.steps is not None:
        over["total_steps"] = args.steps
    if args.reading is not None:
        if not isinstance(over.get("exploration", {}), dict):
            raise UserError("--reading conflicts with --set exploration=...")
        over.setdefault("exploration", {})["reading"] = args.reading
    return load_preset(args.preset, scenario=args.scenario.replace("-", "_"), agent=args.agent,
                       **over)


def check_out(path, config, resume: bool) -> Path:
    """--out as a Path; UserError unless it can take this run: a folder (or creatable), not
    already holding a run unless --resume, and when resuming an intact state.ckpt written
    for `config`."""
    from hybridhrl.agents import checkpoint as ckpt
    from hybridhrl.train.driver import resumable_under

    out = check_output_dir(path, what="--out folder")
    present = [name for name in RUN_FILES if (out / name).exists()]
    if not present:
        return out
    if not resume:
        raise UserError(f"--out {str(out)!r} already holds a training run ({', '.join(present)}"
                        "); pass --resume to continue it, or choose another folder")
    state = out / "state.ckpt"
    if not state.is_file():
        raise UserError(f"--out {str(out)!r} holds a run ({', '.join(present)}) but no "
                        "state.ckpt to resume from; choose another folder")
    head = ckpt.read_header(state)  # CheckpointError for a truncated or foreign file
    if head["kind"] != "train_state":
        raise UserError(f"{str(state)!r} holds {head['kind']!r}, not a training state")
    if not resumable_under(head.get("config"), config):
        raise UserError(f"{str(state)!r} was written for another config (scenario "
                        f"{head.get('scenario')!r}, agent {head.get('agent')!r}); resume with "
                        "the same preset and options (--steps may only grow), or use a fresh "
                        "--out folder")
    return out


def _check_tensorboard(args) -> None:
    if not args.tensorboard:
        return
    if args.out is None:
        raise UserError("--tensorboard needs --out (the events go to OUT/tensorboard)")
    from hybridhrl.train.logs import INSTALL_HINT

    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        raise UserError(f"--tensorboard needs tensorboardX: {INSTALL_HINT}") from None


def run_peer_command(args) -> int:
    """`--agent ppo|pqn`: the peer learner's run (train.peer.run_peer) into --out."""
    agent = args.agent
    _refuse_options(args, "rejax trains in one program: no checkpoints to resume, no curves")
    out = check_out(args.out, None, resume=False)
    try:
        from hybridhrl.train import peer

        peer.learner(agent)
    except ImportError as err:
        raise UserError(f"--agent {agent} needs the rl extra: pip install 'hybridhrl[rl]' "
                        f"({err})") from None
    if args.preset not in peer.PRESET_STEPS:
        raise UserError(f"--preset {args.preset!r}: with --agent {agent} choose one of "
                        f"{', '.join(peer.PRESET_STEPS)}")
    over = parse_overrides(args.set)
    _own_option_conflicts(over, args)
    base = peer.preset_config(agent, args.preset, args.scenario.replace("-", "_"),
                              args.seeds if args.seeds is not None else 1).to_dict()
    if args.steps is not None:
        over["total_steps"] = args.steps
    config = peer.config_from_dict(with_overrides(base, over))
    from hybridhrl.evaluate.seeds import train_seed

    make_dir(out)
    summary = peer.run_peer(config, out, seed=train_seed(0) if args.seed is None else args.seed,
                            final_eval=not args.no_eval,
                            log=(lambda *_: None) if args.no_progress else print)
    print(f"trained {agent} on {config.scenario}: {config.num_seeds} seed(s), "
          f"{summary['env_steps_per_seed']} env steps per seed, {summary['wall_s']:.1f} s "
          f"({summary['env_steps_per_s']:,.0f} env steps/s in training)")
    _closing_lines(summary, out)
    return 0


def with_overrides(base: dict, over: dict) -> dict:
    """A peer or distilled run's header config `base` with the --set fields `over`, the
    `network` group merged key by key (UserError when --set gives it as a non-object)."""
    network = over.get("network", {})
    if not isinstance(network, dict):
        raise UserError(f"--set network={json.dumps(network)}: network must be an object, e.g. "
                        "--set network.hidden=[64,64]")
    return {**base, **over, "network": {**base["network"], **network}}


def _refuse_options(args, why: str) -> None:
    """UserError for the options a run of --agent `args.agent` has no use for."""
    for flag, given in (("--resume", args.resume), ("--reading", args.reading is not None),
                        ("--tensorboard", args.tensorboard)):
        if given:
            raise UserError(f"{flag} is not available with --agent {args.agent} ({why})")
    if args.out is None:
        raise UserError(f"--agent {args.agent} needs --out (the run folder: policy.ckpt, "
                        "eval.json)")


def _closing_lines(summary: dict, out) -> None:
    if summary.get("final_eval"):
        print("  " + _metrics_line(summary["final_eval"], HEADLINE))
        print("  " + _metrics_line(summary["final_eval"], DETAIL))
    print(f"  results in {out}")


def run_distill_command(args) -> int:
    """`--agent distill`: the distilled planner's run (train.distill.run_distill) into --out."""
    from hybridhrl.train import distill

    _refuse_options(args, "the distillation trains in rounds, with no checkpoints to resume "
                    "and no curves")
    if args.steps is not None:
        raise UserError("--steps is not available with --agent distill (its budget is labelled "
                        "decisions: --set teacher_episodes=N, rounds=N, dagger_max=N)")
    out = check_out(args.out, None, resume=False)
    if args.preset not in distill.PRESETS:
        raise UserError(f"--preset {args.preset!r}: with --agent distill choose one of "
                        f"{', '.join(distill.PRESETS)}")
    over = parse_overrides(args.set)
    _own_option_conflicts(over, args)
    base = distill.preset_config(args.preset, args.seeds if args.seeds is not None else 1,
                                 scenario=args.scenario.replace("-", "_")).to_dict()
    config = distill.config_from_dict(with_overrides(base, over))
    from hybridhrl.evaluate.seeds import train_seed

    make_dir(out)
    summary = distill.run_distill(config, out,
                                  seed=train_seed(0) if args.seed is None else args.seed,
                                  final_eval=not args.no_eval,
                                  log=(lambda *_: None) if args.no_progress else print)
    labels = ", ".join(str(s["labels"]) for s in summary["seeds"])
    print(f"trained distill on {config.scenario}: {config.num_seeds} seed(s), {labels} labelled "
          f"decisions, {summary['wall_s']:.1f} s")
    _closing_lines(summary, out)
    return 0


def run(args) -> int:
    if args.agent in PEER_AGENTS:
        return run_peer_command(args)
    if args.agent == DISTILL_AGENT:
        return run_distill_command(args)
    if args.resume and args.out is None:
        raise UserError("--resume needs --out (the run folder to continue)")
    config = build_config(args)
    _check_tensorboard(args)
    out = None if args.out is None else check_out(args.out, config, args.resume)

    from hybridhrl.evaluate.seeds import train_seed
    from hybridhrl.train.driver import run_training

    seed = train_seed(0) if args.seed is None else args.seed
    if out is not None:
        make_dir(out)  # every check passed: only now is anything created
    tb_dir = out / "tensorboard" if args.tensorboard else None
    summary = run_training(config, out, seed=seed, resume=args.resume,
                           progress=not args.no_progress, final_eval=not args.no_eval,
                           tensorboard_dir=tb_dir)
    print(f"trained {config.agent} on {config.scenario}: {config.num_seeds} seed(s), "
          f"{summary['env_steps_per_seed']} env steps per seed, {summary['wall_s']:.1f} s")
    if summary.get("final_eval"):
        print("  " + _metrics_line(summary["final_eval"], HEADLINE))
        print("  " + _metrics_line(summary["final_eval"], DETAIL))
    if summary.get("validation_safe_success"):
        print("  " + validation_line(summary["validation_safe_success"]))
    if summary.get("final_eval_ensemble"):
        print(f"  ensembles of {config.ensemble_size} seeds: "
              + _metrics_line(summary["final_eval_ensemble"], HEADLINE))
    if out is not None:
        print(f"  results in {out}")
    return 0


# The closing summary: the README's headline figures, then the paper's other columns.
HEADLINE = ("success", "forced_brake", "safe_success", "comfortable")
DETAIL = ("collision", "off_road", "timeout", "behavior_reward", "throttle_reward",
          "steering_reward", "steps")


def validation_line(v: dict) -> str:
    """Each seed's best validation safe success (its chunk) and last, in percent."""
    return "validation safe success per seed, best (chunk) / last: " + ", ".join(
        f"{100 * b:.1f} ({ch}) / {100 * x:.1f}"
        for b, ch, x in zip(v["best"], v["best_chunk"], v["last"], strict=True))


def _metrics_line(fe: dict, keys) -> str:
    """'success 0.923±0.011  forced brake ...' of `keys` from an aggregate over seeds (or
    ensembles); keys it lacks are left out."""
    return "  ".join(f"{k.replace('_', ' ')} {fe[k]['mean']:.3f}±{fe[k]['std']:.3f}"
                     for k in keys if k in fe)
