"""The one policy registry: a name or a checkpoint path -> an `agents.base.Policy`.

    policy = load_policy("rule", "left_turn")            # the tuned rule baseline
    policy = load_policy("runs/lt", "left_turn", train_seed=2)   # a `hybridhrl train` run

Names: `rule` (the paper's baseline with its tuned thresholds), `lookahead` (the causal
reference: a planner that samples futures of the JAX world, `agents.lookahead`), `scripted`
(a rule-free demo driver) and `random`. Anything else is read as a checkpoint: a `.ckpt` file or a
`hybridhrl train --out` folder (its policy.ckpt). `evaluate`, `render` and `oracle`
all resolve policies here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from hybridhrl.scenarios.base import SCENARIO_NAMES, canonical_name


def _rule(scenario: str):
    from hybridhrl.agents.rule import RulePolicy, tuned_thresholds

    return RulePolicy(scenario, tuned_thresholds(scenario))


def _scripted(scenario: str):
    from hybridhrl.agents.scripted import ScriptedDriver

    return ScriptedDriver(scenario)


def _lookahead(scenario: str):
    from hybridhrl.agents.lookahead import LookaheadPlanner

    return LookaheadPlanner(scenario)


def _random(scenario: str):
    from hybridhrl.agents.scripted import RandomDriver

    del scenario
    return RandomDriver()


# name -> factory(scenario) -> Policy (factories import their agent lazily).
POLICIES: dict[str, Callable] = {"rule": _rule, "lookahead": _lookahead,
                                 "scripted": _scripted, "random": _random}


def policy_names() -> list[str]:
    return sorted(POLICIES)


def checkpoint_file(name_or_path: str) -> Path | None:
    """The checkpoint file `name_or_path` names: a .ckpt path, any existing file, or a
    `hybridhrl train --out` folder (its policy.ckpt); None for a policy name or anything
    else."""
    if name_or_path in POLICIES:
        return None
    p = Path(str(name_or_path))
    if p.is_dir():
        return p / "policy.ckpt"
    return p if p.suffix == ".ckpt" or p.is_file() else None


def checkpoint_scenario(name_or_path: str) -> str | None:
    """The scenario the checkpoint `name_or_path` was trained on (its header; raises
    CheckpointError for a bad file); None for a policy name."""
    path = checkpoint_file(name_or_path)
    if path is None:
        return None
    from hybridhrl.agents.checkpoint import read_header

    return read_header(_existing(path, name_or_path))["scenario"]


def _existing(path: Path, name_or_path: str) -> Path:
    """`path`, or ValueError when a run folder holds no policy checkpoint."""
    if path.name == "policy.ckpt" and Path(str(name_or_path)).is_dir() and not path.exists():
        raise ValueError(f"folder {str(name_or_path)!r} holds no policy.ckpt (a `hybridhrl "
                         "train --out` folder has one once its run has finished)")
    return path


def observation_of(policy) -> str:
    """The observation mode `policy` reads ('paper' unless it says otherwise)."""
    return getattr(policy, "observation", "paper")


def env_for(scenario: str, policy):
    """The `IntersectionEnv` of `scenario` that feeds `policy` its observation."""
    from hybridhrl.env.env import IntersectionEnv

    return IntersectionEnv(canonical_name(scenario), observation=observation_of(policy))


def load_policy(name_or_path: str, scenario: str, ensemble: bool = False,
                train_seed: int | None = None):
    """The Policy called `name_or_path` for `scenario` ('left_turn' / 'left-turn', ...). For a
    checkpoint: its training seed `train_seed` (default 0), or with `ensemble` the ensemble
    of all its seeds.

    Raises ValueError (a CheckpointError for a bad file) naming the allowed choices for an
    unknown scenario or policy, and for a train_seed given to a named policy, given with
    `ensemble`, or out of the checkpoint's range.
    """
    name = canonical_name(str(scenario))
    if name not in SCENARIO_NAMES:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of "
                         f"{sorted(s.replace('_', '-') for s in SCENARIO_NAMES)}")
    if ensemble and train_seed is not None:
        raise ValueError(f"train_seed = {train_seed}: an ensemble holds all the seeds of a "
                         "checkpoint; give one or the other")
    if name_or_path in POLICIES:
        if ensemble:
            raise ValueError(f"ensemble: policy {name_or_path!r} is not a checkpoint; an "
                             "ensemble averages the seeds of a trained checkpoint")
        if train_seed is not None:
            raise ValueError(f"train_seed: policy {name_or_path!r} is not a checkpoint; only "
                             "a trained checkpoint has training seeds")
        return POLICIES[name_or_path](name)
    path = checkpoint_file(name_or_path)
    if path is None:
        raise ValueError(f"unknown policy {name_or_path!r}; choose one of {policy_names()} "
                         "or give a checkpoint (a .ckpt file or a `hybridhrl train --out` "
                         "folder)")
    from hybridhrl.agents.checkpoint import load_policy_checkpoint, read_header

    trained_on = read_header(_existing(path, name_or_path))["scenario"]  # before loading
    if trained_on != name:
        raise ValueError(f"checkpoint {str(path)!r} was trained on {trained_on!r}; "
                         f"evaluate it with --scenario {trained_on.replace('_', '-')}")
    policy, _ = load_policy_checkpoint(path, seed=0 if train_seed is None else train_seed,
                                       ensemble=ensemble)
    return policy
