"""Typed, frozen training configuration and the named presets (hybridhrl/configs/*.json).

A `TrainConfig` fixes everything that shapes the compiled training program (static: sizes,
bins, steps) plus the numeric knobs. Presets are JSON files named after the preset (`smoke`,
`quick`, `paper`, `paper-conflict`, `paper-ensemble`, `paper-comfort`, `paper-lambda`)
holding a partial config (nested dicts); `load_preset(name, **overrides)` fills the rest
from the defaults below. Per-scenario overrides live under the key `"per_scenario":
{"left_turn": {...}, "go_straight": {...}}`; a preset may start from another one, named in
`"base"`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from hybridhrl._checks import check_bool, check_choice, check_int, check_range
from hybridhrl._io import CONFIG_DIR
from hybridhrl.agents.names import (
    AGENT_ARCHITECTURE,
    AGENTS,
    DISTILL_AGENT,
    HEURISTIC_AGENTS,
    PEER_AGENTS,
)
from hybridhrl.control.pid import CONTROLLERS
from hybridhrl.control.waypoints import LOOKAHEAD_MODES, holds_default_waypoint
from hybridhrl.env.params import OBSERVATION_MODES, default_params, param_names
from hybridhrl.scenarios.base import SCENARIO_NAMES, canonical_name
from hybridhrl.train.names import EXPLORATION_READINGS, PRESETS

SEED_MAX = 2**31 - 1  # PRNG seeds are int32


def _real(owner: str, name: str, value, *args, **kwargs) -> None:
    """`check_range` for one real number (a list or an array is refused, unlike for
    EnvParams, whose leaves may be batches)."""
    if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim):
        raise ValueError(f"{owner}.{name} = {value!r} must be a number")
    check_range(owner, name, value, *args, **kwargs)


def _numbers(owner: str, name: str, value, low: float, high: float, integer: bool = False,
             max_len: int = 64) -> tuple:
    """`value` (a non-empty list of numbers in [low, high], integers when `integer`) as a
    tuple; ValueError naming `owner.name` otherwise."""
    kind = "integers" if integer else "numbers"
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") \
            or not 1 <= len(value) <= max_len:
        raise ValueError(f"{owner}.{name} = {value!r} must be a list of 1 to {max_len} {kind} "
                         f"in [{low}, {high}]")
    for v in value:
        if integer:
            check_int(owner, name, v, int(low), int(high))
        else:
            _real(owner, name, v, low, high)
    return tuple(int(v) if integer else float(v) for v in value)


def _sub_config(owner: str, name: str, value, cls):
    """`value` as a `cls` (NetworkConfig / ExplorationConfig): an instance, or a dict of its
    fields; ValueError naming the field for anything else or an unknown key."""
    if isinstance(value, cls):
        return value
    names = sorted(f.name for f in dataclasses.fields(cls))
    if not isinstance(value, dict):
        raise ValueError(f"{owner}.{name} = {value!r} must be an object of {cls.__name__} "
                         f"fields, or set one as {name}.<field>; fields: {names}")
    bad = sorted(k for k in value if k not in names)
    if bad:
        raise ValueError(f"{cls.__name__} has no field {bad[0]!r}; known: {names}")
    return cls(**value)


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Network sizes and the discrete action sets.

    Attributes:
      hidden: hidden layer widths of every Q-network.
      throttle_bins: number of throttle/brake values, evenly spaced in [-1, 1] (two-layer, DDQN).
      steer_bins: number of steering values, evenly spaced in [-1, 1].
      lateral_offsets: three-layer waypoint offsets from the option's reference path [m].
      speed_levels: three-layer waypoint speeds as factors of the option's speed profile.
      lookahead: three-layer waypoint distance along the reference path [m] ('fixed').
      lookahead_mode: 'fixed' (`lookahead`) or 'controller': the options' controllers' own
        speed-dependent look-ahead (`control.waypoints.WaypointGrid`).
      waypoints_on_road: three-layer candidates that would put the ego's box off the road
        are moved back onto the option's path (`WaypointGrid.on_road`).
      waypoint_margin: the greedy three-layer agent leaves the option's own waypoint only for
        a candidate whose Q-value is higher by more than this (`WaypointGrid.margin`; 0: the
        paper's argmax).
      option_margin: the greedy behavior layer leaves the option it holds only for one whose
        Q-value is higher by more than this (`AgentSpec.option_margin`; 0: the argmax).
      commit: left turn only: GO, once chosen, is held to the end of the episode (the
        look-ahead planner's plan family, wait then commit; `AgentSpec.commit`).
    """

    hidden: tuple = (128, 128)
    throttle_bins: int = 9
    steer_bins: int = 9
    lateral_offsets: tuple = (-1.0, -0.5, 0.0, 0.5, 1.0)
    speed_levels: tuple = (0.0, 0.5, 1.0, 1.25)
    lookahead: float = 8.0
    lookahead_mode: str = "fixed"
    waypoints_on_road: bool = False
    waypoint_margin: float = 0.0
    option_margin: float = 0.0
    commit: bool = False

    def __post_init__(self):
        o = "NetworkConfig"
        check_bool(o, "commit", self.commit)
        _real(o, "waypoint_margin", self.waypoint_margin, 0.0, 100.0)
        _real(o, "option_margin", self.option_margin, 0.0, 100.0)
        check_choice(o, "lookahead_mode", self.lookahead_mode, LOOKAHEAD_MODES)
        check_bool(o, "waypoints_on_road", self.waypoints_on_road)
        object.__setattr__(self, "hidden", _numbers(o, "hidden", self.hidden, 1, 65536,
                                                    integer=True, max_len=16))
        object.__setattr__(self, "lateral_offsets",
                           _numbers(o, "lateral_offsets", self.lateral_offsets, -10.0, 10.0))
        object.__setattr__(self, "speed_levels",
                           _numbers(o, "speed_levels", self.speed_levels, 0.0, 10.0))
        check_int(o, "throttle_bins", self.throttle_bins, 2, 101)
        check_int(o, "steer_bins", self.steer_bins, 2, 101)
        _real(o, "lookahead", self.lookahead, 0.0, 100.0, low_open=True)
        if self.waypoint_margin > 0.0 and not holds_default_waypoint(self.lateral_offsets,
                                                                     self.speed_levels):
            raise ValueError(f"{o}.waypoint_margin = {self.waypoint_margin!r} needs the "
                             "option's own waypoint among the candidates: lateral_offsets "
                             "holding 0.0 and speed_levels holding 1.0")


@dataclasses.dataclass(frozen=True)
class ExplorationConfig:
    """Adjusted heuristic exploration (Algorithms 1-2) and plain epsilon-greedy.

    Attributes:
      reading: 'paper_box' (exploration periods act with the rule, Gaussian noise with
        probability epsilon) or 'paper_text' (epsilon is the probability of following the
        noised rule instead of the greedy network).
      period_episodes: k, episodes per period; periods alternate exploration / greedy.
      eta: epsilon factor in (0, 1]: epsilon *= eta when returns improve, /= eta otherwise.
      eps_min: lower clip of epsilon (upper clip is 1).
      action_noise: std of the Gaussian noise on continuous controls (units of [-1, 1]).
      threshold_noise: std of the log-normal factor on the rule's thresholds (option noise).
      waypoint_noise_lateral: std of the noise on the rule's waypoint position [m] (3-layer).
      waypoint_noise_speed: std of the noise on the rule's waypoint speed [m/s] (3-layer).
      greedy_eps_start: epsilon-greedy (baselines): initial probability of a random action.
      greedy_eps_end: final probability.
      greedy_decay_steps: env steps per env over which it decays linearly.
    """

    reading: str = "paper_box"
    period_episodes: int = 8
    eta: float = 0.98
    eps_min: float = 0.05
    action_noise: float = 0.3
    threshold_noise: float = 0.3
    waypoint_noise_lateral: float = 0.7
    waypoint_noise_speed: float = 2.0
    greedy_eps_start: float = 1.0
    greedy_eps_end: float = 0.05
    greedy_decay_steps: int = 2000

    def __post_init__(self):
        o = "ExplorationConfig"
        check_choice(o, "reading", self.reading, EXPLORATION_READINGS)
        check_int(o, "period_episodes", self.period_episodes, 1, 10**6)
        _real(o, "eta", self.eta, 0.0, 1.0, low_open=True)
        _real(o, "eps_min", self.eps_min, 0.0, 1.0)
        for name in ("action_noise", "threshold_noise", "waypoint_noise_lateral",
                     "waypoint_noise_speed"):
            _real(o, name, getattr(self, name), 0.0, 100.0)
        _real(o, "greedy_eps_start", self.greedy_eps_start, 0.0, 1.0)
        _real(o, "greedy_eps_end", self.greedy_eps_end, 0.0, 1.0)
        check_int(o, "greedy_decay_steps", self.greedy_decay_steps, 1, 10**9)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run (one agent, one scenario; seeds are vmapped).

    Attributes:
      scenario: 'left_turn' or 'go_straight'.
      agent: 'hybrid2', 'hybrid3', 'ddqn' or 'hybrid2-noheur'.
      num_seeds: seeds trained side by side (vmap).
      num_envs: B, parallel environments per seed.
      total_steps: env steps per env (iterations); one iteration steps all B envs once.
      chunk_steps: iterations per compiled chunk (one `lax.scan`); logging granularity.
      replay_capacity: transitions held per seed (wraps around).
      batch_size: transitions per gradient update.
      warmup_steps: iterations before the first update.
      updates_per_step: gradient updates per iteration.
      learning_rate: Adam step size.
      gamma: discount per step.
      huber_delta: Huber loss threshold.
      target_period: updates between hard copies into the target networks.
      option_hold: N, steps a behavior option is held (N-step option return, eq. 4).
      option_sequence: L, consecutive options of one environment per sampled run of the
        behavior layer's replay (it must divide batch_size: each update learns from
        batch_size / L runs); 1: single options, the paper's sampling.
      option_lambda: lambda of the behavior layer's Peng's Q(lambda) targets along a run
        (`train.losses.q_lambda_targets`; an episode's end cuts the run); 0: the paper's
        one-step option target (eq. 4). Needs option_sequence > 1.
      stopping_rule: two-layer agents: under the conservative option (WAIT / FOLLOW) the
        learned throttle is capped by that option's controller, so WAIT holds at the stop line
        (DESIGN.md §3: each option has a stopping rule); the throttle layer may still brake.
        On by default: without it the throttle layer, not the behavior layer, ends up deciding
        when to go (measured in docs/experiments.md).
      ensemble_size: K > 1: the final evaluation also evaluates every group of K consecutive
        seeds as one policy that acts on the mean of its members' Q-values
        (`agents.learned.ensemble_networks`; eval_ensemble{g}.json, summary.json
        `final_eval_ensemble`); num_seeds must be a multiple of K. Such a policy costs K
        seeds' training. 1: off.
      snapshot_ensemble: K > 1 (with select_best): keep each seed's K best validation
        checkpoints and ship their ensemble, the policy acting on the mean of their
        Q-values (policy.ckpt leaves (S, K, ...)); needs at least K periodic evaluations.
        Costs no training; evaluation runs K networks. 1: the single best.
      eval_every: chunks between held-out evaluations (0: only at the end).
      eval_cases: held-out cases per periodic evaluation.
      eval_seed: PRNG seed of the held-out cases of the periodic evaluation.
      checkpoint_every: chunks between checkpoints (0: only at the end).
      select_best: the final policy of each seed is the one with the best held-out
        (validation, `eval_seed`, disjoint from the test cases) safe success (no forced hard
        brake; ties broken by the return) over the periodic evaluations, instead of the last
        one (needs eval_every > 0).
      env_overrides: flat EnvParams overrides of the training world, e.g. {"density": 30} or
        {"forced_brake_is_collision": true}; the periodic validation keeps them but with the
        default reward and forced brakes counted apart, the test evaluation uses the
        scenario's defaults.
      observation: 'paper' (the paper's 24 features), 'conflict' (adds each target's and the
        ego's distance to where their paths meet), 'conflict_time' (adds to 'conflict' each
        target's time to reach that point) or 'task_lanes' (the paper's features, go
        straight's targets in the start lane and the lane it changes to, not the nearest
        lane; hybridhrl.env.observation).
      reward_scale: factor on every reward before learning (Q-values stay O(10)); the logged
        rewards are unscaled.
      controller: the controller setting the agent drives with (`control.pid.CONTROLLERS`):
        'paper' (the options' controllers as the paper has them; the two-layer bins applied
        as chosen) or 'comfort' (the options' and the waypoint layer's commands inside
        nuPlan's comfort: acceleration at most 2.0 m/s^2 changing at most 3 m/s^3, yaw
        acceleration at most 1.5 rad/s^2, lateral acceleration at most 4.0 m/s^2; the
        two-layer bins read as the acceleration and angle they command, bounded the same way).
        The rule that the heuristic exploration follows drives with it too.
      network: `NetworkConfig`.
      exploration: `ExplorationConfig`.
    """

    scenario: str = "left_turn"
    agent: str = "hybrid2"
    num_seeds: int = 1
    num_envs: int = 16
    total_steps: int = 2000
    chunk_steps: int = 250
    replay_capacity: int = 50_000
    batch_size: int = 128
    warmup_steps: int = 50
    updates_per_step: int = 1
    learning_rate: float = 1e-3
    gamma: float = 0.98
    huber_delta: float = 1.0
    target_period: int = 250
    option_hold: int = 1
    option_sequence: int = 1
    option_lambda: float = 0.0
    stopping_rule: bool = True
    ensemble_size: int = 1
    snapshot_ensemble: int = 1
    eval_every: int = 0
    eval_cases: int = 100
    eval_seed: int = 12345
    checkpoint_every: int = 0
    select_best: bool = False
    env_overrides: Any = dataclasses.field(default_factory=dict)
    observation: str = "paper"
    reward_scale: float = 0.1
    controller: str = "paper"
    network: NetworkConfig = NetworkConfig()
    exploration: ExplorationConfig = ExplorationConfig()

    def __post_init__(self):
        o = "TrainConfig"
        object.__setattr__(self, "scenario", canonical_name(str(self.scenario)))
        check_choice(o, "scenario", self.scenario, SCENARIO_NAMES)
        check_choice(o, "agent", self.agent, AGENTS)
        ints = {"num_seeds": (1, 1024), "num_envs": (1, 65536), "total_steps": (1, 10**9),
                "chunk_steps": (1, 10**7), "replay_capacity": (1, 10**8),
                "batch_size": (1, 10**6), "warmup_steps": (0, 10**9),
                "updates_per_step": (0, 1000), "target_period": (1, 10**9),
                "option_hold": (1, 1000), "option_sequence": (1, 1024),
                "eval_every": (0, 10**6), "eval_cases": (1, 10**6),
                "checkpoint_every": (0, 10**6), "ensemble_size": (1, 1024),
                "snapshot_ensemble": (1, 64), "eval_seed": (0, SEED_MAX)}
        for name, (lo, hi) in ints.items():
            check_int(o, name, getattr(self, name), lo, hi)
        if self.num_seeds % self.ensemble_size:
            raise ValueError(f"{o}.ensemble_size = {self.ensemble_size} must divide num_seeds "
                             f"= {self.num_seeds} (the seeds are grouped into ensembles)")
        for name in ("stopping_rule", "select_best"):
            check_bool(o, name, getattr(self, name))
        if self.snapshot_ensemble > 1 and not (self.select_best and self.eval_every > 0):
            raise ValueError(f"{o}.snapshot_ensemble = {self.snapshot_ensemble} needs "
                             "select_best = true and eval_every > 0 (it keeps the best "
                             "validation checkpoints)")
        if 1 < self.snapshot_ensemble > self.num_evaluations:
            raise ValueError(f"{o}.snapshot_ensemble = {self.snapshot_ensemble} is more than "
                             f"the run's {self.num_evaluations} periodic evaluations")
        _real(o, "learning_rate", self.learning_rate, 0.0, 1.0, low_open=True)
        _real(o, "gamma", self.gamma, 0.0, 1.0)
        _real(o, "huber_delta", self.huber_delta, 0.0, 1e6, low_open=True)
        _real(o, "option_lambda", self.option_lambda, 0.0, 1.0)
        if self.batch_size % self.option_sequence:
            raise ValueError(f"{o}.option_sequence = {self.option_sequence} must divide "
                             f"batch_size = {self.batch_size} (batch_size / option_sequence "
                             "runs per update)")
        if self.option_lambda > 0 and self.option_sequence == 1:
            raise ValueError(f"{o}.option_lambda = {self.option_lambda} needs option_sequence "
                             "> 1 (the return runs along consecutive options)")
        check_choice(o, "observation", self.observation, OBSERVATION_MODES)
        check_choice(o, "controller", self.controller, tuple(CONTROLLERS))
        _real(o, "reward_scale", self.reward_scale, 0.0, 1e6, low_open=True)
        object.__setattr__(self, "network", _sub_config(o, "network", self.network,
                                                        NetworkConfig))
        object.__setattr__(self, "exploration", _sub_config(o, "exploration", self.exploration,
                                                            ExplorationConfig))
        if not isinstance(self.env_overrides, dict):
            raise ValueError(f"{o}.env_overrides = {self.env_overrides!r} must be an object of "
                             'EnvParams fields, e.g. {"density": 30}')
        object.__setattr__(self, "env_overrides", dict(self.env_overrides))
        self.env_params()  # ValueError naming the EnvParams field for a bad override
        if self.network.commit and self.scenario != "left_turn":
            raise ValueError(f"{o}.network.commit = true applies to the left turn only (go "
                             "straight must leave its lane change for FOLLOW)")
        if self.network.commit and self.agent == "ddqn":
            raise ValueError(f"{o}.network.commit = true needs the behavior options (hybrid2 "
                             "or hybrid3); the flat DDQN has none")

    def env_params(self):
        """The training world's `EnvParams`: the scenario's defaults with `env_overrides`
        (each one number: a training world is not a batch of worlds)."""
        try:
            params = default_params(self.scenario, **self.env_overrides)
        except (TypeError, ValueError) as err:  # unknown or bad field, non-string key
            raise ValueError(f"TrainConfig.env_overrides: {err}") from None
        names = param_names(params)
        for key, value in self.env_overrides.items():
            group, field = names[key], key.split(".")[-1]
            where = {"": params, "idm": params.traffic.idm}.get(group) or getattr(params, group)
            owner = f"TrainConfig.env_overrides[{key!r}]"
            if isinstance(getattr(type(where), field, None), bool):
                if not isinstance(value, bool):
                    raise ValueError(f"{owner} = {value!r} must be true or false")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not np.isfinite(value):
                raise ValueError(f"{owner} = {value!r} must be one finite number")
            if isinstance(getattr(type(where), field, None), int) and not isinstance(value, int):
                raise ValueError(f"{owner} = {value!r} must be an integer")
        return params

    # Hashable despite the dict field (jit caches key on the config).
    def __hash__(self):
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    @property
    def architecture(self) -> str:
        """'hybrid2', 'hybrid3' or 'ddqn'."""
        return AGENT_ARCHITECTURE[self.agent]

    @property
    def heuristic(self) -> bool:
        """Whether the agent uses the adjusted heuristic exploration (else epsilon-greedy)."""
        return self.agent in HEURISTIC_AGENTS

    @property
    def num_chunks(self) -> int:
        return -(-self.total_steps // self.chunk_steps)

    @property
    def num_evaluations(self) -> int:
        """Periodic held-out evaluations of the run (every eval_every chunks and the last)."""
        if not self.eval_every:
            return 0
        n = self.num_chunks
        return n // self.eval_every + (n % self.eval_every != 0)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for sub in ("network", "exploration"):
            d[sub] = {k: list(v) if isinstance(v, tuple) else v for k, v in d[sub].items()}
        return d

    def replace(self, **kw) -> TrainConfig:
        return from_dict({**self.to_dict(), **kw})


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


# Options that measured no gain and were removed (docs/experiments.md), with the value that
# made them inert: a config written by an older version with these values still loads.
REMOVED_OPTIONS = {"lr_end_factor": 1.0, "target_tau": 0.0, "policy_ema": 0.0, "grad_clip": 0.0,
                   "demo_margin_weight": 0.0, "commit_rule": False}
REMOVED_IF_INERT = {"demo_margin": "demo_margin_weight"}  # inert whenever that one is


def _drop_removed(d: dict) -> dict:
    """`d` without the removed options at their inert values; ValueError for an active one."""
    out = dict(d)
    for name, inert in REMOVED_OPTIONS.items():
        if name in out:
            if out[name] != inert:
                raise ValueError(f"TrainConfig.{name} = {out[name]!r} was removed (it measured "
                                 f"no gain; see docs/experiments.md); only {inert!r} is read")
            del out[name]
    for name in REMOVED_IF_INERT:
        out.pop(name, None)
    return out


def from_dict(d: dict) -> TrainConfig:
    """Build a config from a (possibly partial, nested) dict; unknown keys are refused."""
    d = _drop_removed(d)
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(d) - fields)
    if unknown:
        hint = ""
        for sub, cls in (("network", NetworkConfig), ("exploration", ExplorationConfig)):
            if unknown[0] in {f.name for f in dataclasses.fields(cls)}:
                hint = f" (did you mean {sub}.{unknown[0]}?)"
        raise ValueError(f"TrainConfig has no field {unknown[0]!r}{hint}; known fields: "
                         f"{sorted(fields)}")
    return TrainConfig(**d)


def preset_path(name: str) -> Path:
    p = CONFIG_DIR / f"{name}.json"
    if name in PRESETS and p.is_file():
        return p
    raise ValueError(f"preset = {name!r} is not allowed; choose one of {list(PRESETS)}")


def _read_preset(name: str, seen: tuple = ()) -> dict:
    """The raw dict of preset `name` (a name or a JSON path), its `"base"` preset merged under
    it (a relative JSON path there is relative to this preset's folder; the keys starting
    with '_' are comments and dropped)."""
    path = Path(name) if name.endswith(".json") else preset_path(name)
    if path.resolve() in seen:
        raise ValueError(f"preset {name!r}: its 'base' chain comes back to itself")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"preset file {str(path)!r} does not exist; give one of "
                         f"{list(PRESETS)} or a JSON config file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"preset file {str(path)!r} cannot be read: "
                         f"{getattr(err, 'strerror', None) or err}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"preset file {str(path)!r} is not valid JSON: {err}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"preset file {str(path)!r} holds a JSON {type(doc).__name__}; a "
                         "preset is an object of TrainConfig fields")
    raw = {k: v for k, v in doc.items() if not k.startswith("_")}
    base = raw.pop("base", None)
    if base is None:
        return raw
    if not isinstance(base, str):
        raise ValueError(f"preset {name!r}: base = {base!r} must be a preset name or JSON path")
    if base.endswith(".json") and not Path(base).is_absolute():
        base = str(path.parent / base)
    return _merge(_read_preset(base, (*seen, path.resolve())), raw)


def _block(preset: str, key: str, blocks, which: str) -> dict:
    """Preset `preset`'s `key` block (per_scenario / per_agent) for `which`, checked."""
    if not isinstance(blocks, dict) or not isinstance(blocks.get(which, {}), dict):
        raise ValueError(f"preset {preset!r}: {key} must map names to objects of "
                         f"TrainConfig fields")
    return blocks.get(which, {})


def load_preset(name: str, scenario: str = "left_turn", agent: str = "hybrid2",
                **overrides) -> TrainConfig:
    """The preset `name` (one of PRESETS or a JSON path) for scenario and agent.

    A preset may name another in `"base"`: it then holds only what it changes (nested dicts,
    `per_scenario` included, merge key by key). `"per_agent": {"hybrid2": {...}}` blocks may
    sit at the top or inside a scenario's block (then they apply to that scenario alone)."""
    raw = _read_preset(name)
    scenario = canonical_name(scenario)
    per_scen = _block(name, "per_scenario", raw.pop("per_scenario", {}), scenario)
    merged = _merge(raw, per_scen)
    per_agent = _block(name, "per_agent", merged.pop("per_agent", {}), agent)
    merged = _merge(_merge(merged, per_agent), overrides)
    return from_dict({**merged, "scenario": scenario, "agent": agent})


def check_checkpoint_config(path, config: dict) -> None:
    """CheckpointError unless `config` (a header's) is a training config this version reads:
    every field known, nested ones included (options removed at their inert values still
    load, as `train.config.from_dict` reads them), and every value valid. A field from
    another version is refused by name rather than ignored: the networks would be rebuilt
    without it."""
    from hybridhrl.agents.checkpoint import CheckpointError

    if config.get("agent") in (*PEER_AGENTS, DISTILL_AGENT):  # train.peer, train.distill
        if config.get("agent") == DISTILL_AGENT:
            from hybridhrl.train.distill import config_from_dict
        else:
            from hybridhrl.train.peer import config_from_dict

        try:
            config_from_dict(config)
        except (TypeError, ValueError) as err:
            raise CheckpointError(f"checkpoint {str(path)!r} has a config this version "
                                  f"cannot read ({err})") from None
        return
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = [k for k in config if k not in known | set(REMOVED_OPTIONS)
               | set(REMOVED_IF_INERT)]
    for sub, cls in (("network", NetworkConfig), ("exploration", ExplorationConfig)):
        if isinstance(config.get(sub), dict):
            names = {f.name for f in dataclasses.fields(cls)}
            unknown += [f"{sub}.{k}" for k in config[sub] if k not in names]
    if unknown:
        raise CheckpointError(f"checkpoint {str(path)!r} has a config field this version "
                              f"does not know: {unknown[0]!r} (written by another hybridhrl "
                              "version?)")
    try:
        from_dict(config)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} has a config this version cannot "
                              f"read ({err})") from None
