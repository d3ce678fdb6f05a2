"""Policy lookup by name (and, later, by checkpoint path) for evaluation and rendering.

`load_policy(name_or_path, scenario)` returns an `agents.base.Policy`. Extend `POLICY_FACTORIES`
(name -> factory(scenario) -> Policy), or `load_policy` for paths (the training helper's
checkpoints). `hybridhrl render --policy` resolves names through
`hybridhrl.commands.policies.resolve_policy`, which falls back to `load_policy`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from hybridhrl.scenarios.base import SCENARIO_NAMES, canonical_name


def _rule(scenario: str):
    from hybridhrl.agents.rule import RulePolicy
    from hybridhrl.evaluate.tune import load_preset

    return RulePolicy(scenario, load_preset(scenario))


POLICY_FACTORIES: dict[str, Callable] = {"rule": _rule}


def checkpoint_file(name_or_path: str) -> Path | None:
    """The checkpoint file `name_or_path` names: a .ckpt file, or a `hybridhrl train --out`
    folder (its policy.ckpt); None for a policy name."""
    if name_or_path in POLICY_FACTORIES:
        return None
    p = Path(str(name_or_path))
    if p.is_dir():
        return p / "policy.ckpt"
    return p if p.suffix == ".ckpt" else None


def _checkpoint(p: Path, scenario: str, ensemble: bool = False, train_seed: int = 0):
    """A trained agent from `hybridhrl train` output (`checkpoint_file`): its training seed
    `train_seed`, or with `ensemble` all its seeds acting on their mean Q-values."""
    from hybridhrl.train.driver import load_policy_checkpoint

    policy, header = load_policy_checkpoint(p, seed=train_seed, ensemble=ensemble)
    if header["scenario"] != scenario:
        raise ValueError(f"checkpoint {str(p)!r} was trained on {header['scenario']!r}; "
                         f"evaluate it with --scenario {header['scenario'].replace('_', '-')}")
    return policy


def observation_of(policy) -> str:
    """The observation mode `policy` reads ('paper' unless it says otherwise)."""
    return getattr(policy, "observation", "paper")


def env_for(scenario: str, policy):
    """The `IntersectionEnv` of `scenario` that feeds `policy` its observation."""
    from hybridhrl.env.env import IntersectionEnv

    return IntersectionEnv(canonical_name(scenario), observation=observation_of(policy))


def policy_names() -> list[str]:
    return sorted(POLICY_FACTORIES)


def refuse_train_seed(name: str, train_seed: int | None) -> None:
    """Raise ValueError when a training seed is asked of `name`, a policy that is not a
    checkpoint (the rule, or `render`'s scripted and random drivers)."""
    if train_seed is not None:
        raise ValueError(f"train_seed: policy {name!r} is not a checkpoint; only a trained "
                         "checkpoint has training seeds")


def load_policy(name_or_path: str, scenario: str, ensemble: bool = False,
                train_seed: int | None = None):
    """The Policy called `name_or_path` for `scenario` ('left_turn' / 'left-turn', ...). For a
    checkpoint: its training seed `train_seed` (default 0), or with `ensemble` the ensemble
    of all its seeds.

    Raises ValueError naming the allowed choices for an unknown scenario or policy, and for a
    train_seed given to a named policy, given with `ensemble`, or out of the checkpoint's range.
    """
    name = canonical_name(str(scenario))
    if name not in SCENARIO_NAMES:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of "
                         f"{sorted(s.replace('_', '-') for s in SCENARIO_NAMES)}")
    if ensemble and train_seed is not None:
        raise ValueError(f"train_seed = {train_seed}: an ensemble holds all the seeds of a "
                         "checkpoint; give one or the other")
    if name_or_path in POLICY_FACTORIES:
        if ensemble:
            raise ValueError(f"ensemble: policy {name_or_path!r} is not a checkpoint; an "
                             "ensemble averages the seeds of a trained checkpoint")
        refuse_train_seed(name_or_path, train_seed)
        return POLICY_FACTORIES[name_or_path](name)
    path = checkpoint_file(name_or_path)
    if path is not None:
        return _checkpoint(path, name, ensemble, 0 if train_seed is None else train_seed)
    raise ValueError(f"unknown policy {name_or_path!r}; choose one of {policy_names()}")
