"""The peer learners: rejax's PPO (`train.ppo`) and PQN (`train.pqn`) on the behavior level.

    config = preset_config("pqn", "paper", "left_turn", num_seeds=5)
    summary = run_peer(config, "runs/lt_pqn")      # policy.ckpt, eval*.json, summary.json

What a user of the JAX RL libraries would try first (`hybridhrl.env.gymnax`, the behavior
level: one of two options each 0.1 s step, the options' controllers drive, the env's scalar
default reward), in the world our agents train in (`TRAIN_WORLD`: a forced brake ends the
training episode as a collision, the `paper` preset's override), with one fixed budget per
seed. All seeds of a run train side by side in one compiled program (`jax.vmap` over their
keys). The shipped policy of a seed is its last network, greedy (`agents.ppo.PPOPolicy`),
evaluated by the project's harness on the test cases as every other method. No
validation-based selection: the library used as it comes.

A learner's module gives its frozen config class (static, shape-fixing fields apart from the
algorithm's numbers; `agent`, `to_dict`, `iteration_steps`; `config_from_dict` reads it
back), `CONFIG` (that class), `SMOKE_ROLLOUT` (the smoke preset's small program), `make_algo(config,
report)` (the rejax algorithm) and `actors_of(train state, config)` (the seeds' networks as one
stacked `agents.ppo.PPOActor`).

Needs the `rl` extra (`pip install 'hybridhrl[rl]'`: gymnax and rejax).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import jax
import numpy as np

from hybridhrl import __version__
from hybridhrl._checks import check_choice
from hybridhrl._io import atomic_write_json
from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.ppo import policy_of
from hybridhrl.env.gym_registration import ENV_IDS
from hybridhrl.env.params import OBSERVATION_MODES
from hybridhrl.evaluate.seeds import NUM_TEST_CASES
from hybridhrl.scenarios.base import SCENARIO_NAMES
from hybridhrl.train.driver import aggregate_evals, seed_evaluations

TRAIN_WORLD = {"forced_brake_is_collision": True}  # the agents' training world (paper.json)
PROGRESS_POINTS = 20  # progress reports per run (at most)
# Env steps per seed of each preset (the paper preset's: 20 x 2^20, the 20M).
PRESET_STEPS = {"smoke": 2**15, "quick": 2**21, "paper": 20 * 2**20}
LEARNERS = {"ppo": "hybridhrl.train.ppo", "pqn": "hybridhrl.train.pqn"}  # agent -> module
INTEGER_FIELDS = ("num_seeds", "total_steps", "num_envs", "num_steps", "num_minibatches",
                  "num_epochs")


@dataclasses.dataclass(frozen=True)
class PeerConfig:
    """The fields every peer learner's run has; a learner's config class adds its algorithm's.
    Static (shape-fixing): num_seeds, num_envs, num_steps, num_minibatches, num_epochs,
    total_steps (and the network).

    total_steps: env steps per seed, a multiple of num_envs x num_steps (one iteration).
    num_envs x num_steps: the rollout of one iteration, split into num_minibatches for each
      of num_epochs passes.
    observation: the env's observation mode (`env.params.OBSERVATION_MODES`; the paper's by
      default, as the HybridHRL `paper` preset).
    env_overrides: flat EnvParams overrides of the training world.
    """

    agent: ClassVar[str] = ""  # the `agent` of the run's config (checkpoint header)
    NETWORK_FIXED: ClassVar[dict] = {}  # network keys the learner does not let one change
    NUMBERS: ClassVar[tuple] = ()  # the algorithm's numbers, each finite and >= 0

    scenario: str
    num_seeds: int = 1
    total_steps: int = PRESET_STEPS["paper"]
    num_envs: int = 512
    num_steps: int = 32
    num_minibatches: int = 4
    num_epochs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.99
    observation: str = "paper"
    env_overrides: dict = dataclasses.field(default_factory=lambda: dict(TRAIN_WORLD))

    def __post_init__(self):
        check_config(self, ("learning_rate", "gamma", *self.NUMBERS))
        check_choice(type(self).__name__, "observation", self.observation, OBSERVATION_MODES)
        object.__setattr__(self, "env_overrides", dict(self.env_overrides))

    @property
    def iteration_steps(self) -> int:
        return self.num_envs * self.num_steps

    def network(self) -> dict:
        """The header's `network` (what a policy loads by)."""
        return dict(self.NETWORK_FIXED)

    def to_dict(self) -> dict:
        """The config as a checkpoint header holds it (with what a policy loads by:
        agent, observation, network)."""
        network = self.network()
        d = {k: v for k, v in dataclasses.asdict(self).items() if k not in network}
        if math.isinf(d.get("max_grad_norm", 0.0)):
            d["max_grad_norm"] = None  # JSON has no infinity
        return {"agent": self.agent, "action_level": "behavior", "network": network, **d}


def learner(agent: str):
    """The module of peer learner `agent` (ValueError naming the choices)."""
    if agent not in LEARNERS:
        raise ValueError(f"agent = {agent!r} is not a peer learner; choose one of "
                         f"{', '.join(LEARNERS)}")
    return importlib.import_module(LEARNERS[agent])


def preset_config(agent: str, preset: str, scenario: str, num_seeds: int = 1):
    """Peer learner `agent`'s run of a reproduction preset: its budget (PRESET_STEPS), and for
    `smoke` the learner's small rollout (and network)."""
    if preset not in PRESET_STEPS:
        raise ValueError(f"preset = {preset!r} must be one of {', '.join(PRESET_STEPS)}")
    module = learner(agent)
    small = module.SMOKE_ROLLOUT if preset == "smoke" else {}
    return module.CONFIG(scenario=scenario, num_seeds=num_seeds,
                         total_steps=PRESET_STEPS[preset], **small)


def config_from_dict(d: dict):
    """The config of a peer run's header config, `to_dict`'s output (`d["agent"]` names the
    learner; ValueError naming an unknown or inconsistent field)."""
    cls = learner(d.get("agent")).CONFIG
    return cls(**header_fields(d, cls))


def check_config(config, numbers: tuple[str, ...]) -> None:
    """ValueError naming the field of `config` (a peer learner's config, `o` its class name)
    for a bad scenario, integer field, rollout split or number of the algorithm
    (`numbers`: finite and >= 0, but max_grad_norm may be infinite)."""
    o = type(config).__name__
    if config.scenario not in SCENARIO_NAMES:
        raise ValueError(f"{o}.scenario = {config.scenario!r} must be one of "
                         f"{sorted(SCENARIO_NAMES)}")
    for name in INTEGER_FIELDS:
        v = getattr(config, name)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{o}.{name} = {v!r} must be an integer >= 1")
    if config.iteration_steps % config.num_minibatches:
        raise ValueError(f"{o}.num_minibatches = {config.num_minibatches} must divide "
                         f"num_envs x num_steps = {config.iteration_steps}")
    if config.total_steps % config.iteration_steps:
        raise ValueError(f"{o}.total_steps = {config.total_steps} must be a multiple of "
                         f"num_envs x num_steps = {config.iteration_steps}")
    for name in numbers:
        v = getattr(config, name)
        if not isinstance(v, int | float) or isinstance(v, bool) or not v >= 0 \
                or (name != "max_grad_norm" and not math.isfinite(v)):
            raise ValueError(f"{o}.{name} = {v!r} must be a finite number >= 0")
    hidden = tuple(config.hidden)
    if not hidden or not all(isinstance(h, int) and h >= 1 for h in hidden):
        raise ValueError(f"{o}.hidden = {config.hidden!r} must be a list of integers >= 1")


def iterations_per_report(config) -> int:
    """Iterations between progress reports: the largest divisor of the run's iterations that
    gives at most PROGRESS_POINTS reports."""
    n = config.total_steps // config.iteration_steps
    return min(d for d in range(1, n + 1) if n % d == 0 and n // d <= PROGRESS_POINTS)


def header_fields(d: dict, cls) -> dict:
    """The keyword arguments of `cls` (a peer config class) from its header config `d`: the
    `network` keys that are fields of `cls` become fields (absent ones keep their defaults);
    those the class fixes (`NETWORK_FIXED`) must hold its value. ValueError naming an unknown
    or inconsistent field."""
    o = cls.__name__
    d = dict(d)
    for key, value in (("agent", cls.agent), ("action_level", "behavior")):
        if d.pop(key, value) != value:
            raise ValueError(f"{o}: {key} must be {value!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    for key, value in dict(d.pop("network", {})).items():
        if key in known:
            d[key] = value
        elif key in cls.NETWORK_FIXED:
            if value != cls.NETWORK_FIXED[key]:
                raise ValueError(f"{o}: network.{key} must be {cls.NETWORK_FIXED[key]!r}")
        else:
            raise ValueError(f"{o}: unknown field 'network.{key}'")
    unknown = [k for k in d if k not in known]
    if unknown:
        raise ValueError(f"{o}: unknown field {unknown[0]!r}")
    if d.get("max_grad_norm", 0.0) is None:
        d["max_grad_norm"] = math.inf
    return d


def make_env(config):
    """(env, env_params) of the behavior level of `config`'s training world."""
    from hybridhrl.env import gymnax as hgx

    env_id = next(i for i, s in ENV_IDS.items() if s == config.scenario)
    return hgx.make(env_id, action_level="behavior", observation=config.observation,
                    **config.env_overrides)


def rejax_options(config) -> dict:
    """The options every peer learner's rejax `create` gets from `config`: the env, the
    budget, the progress points, the rollout's size and the shared numbers."""
    env, env_params = make_env(config)
    c = config
    return dict(env=env, env_params=env_params, total_timesteps=c.total_steps,
                eval_freq=c.iteration_steps * iterations_per_report(c),
                skip_initial_evaluation=True, num_envs=c.num_envs, num_steps=c.num_steps,
                num_minibatches=c.num_minibatches, num_epochs=c.num_epochs,
                learning_rate=c.learning_rate, gamma=c.gamma, max_grad_norm=c.max_grad_norm)


def progress_callback(report: Callable | None):
    """rejax's `eval_callback` that tells `report(env steps per seed)` (a host callback)."""
    import jax.numpy as jnp

    def on_progress(algo, ts, rng):
        del algo, rng
        if report is not None:
            jax.debug.callback(lambda s: report(int(np.max(s))), ts.global_step)
        return jnp.zeros(())

    return on_progress


def make_train(config, report: Callable | None = None):
    """A jitted `train(key) -> rejax train state` of all `num_seeds` seeds of a peer config
    (leaves (S, ...)); seed i trains from `jax.random.split(key, S)[i]`. `report(steps)` (a
    host callback) is told the env steps done per seed at each progress point."""
    algo = learner(config.agent).make_algo(config)
    algo = algo.replace(eval_callback=progress_callback(report))

    def train(key):
        ts, _ = jax.vmap(algo.train)(jax.random.split(key, config.num_seeds))
        return ts

    return jax.jit(train)


def run_peer(config, out_dir, *, seed: int = 0, test_cases: int = NUM_TEST_CASES,
             final_eval: bool = True, log: Callable[[str], object] = print) -> dict:
    """Train every seed, write DIR/policy.ckpt (all seeds' networks), DIR/eval_seed{i}.json
    and eval.json (with `final_eval`: the harness on the test cases) and DIR/summary.json;
    returns the summary with rejax's train state under "state". `log` gets one line per
    progress point."""
    agent = config.agent
    module = learner(agent)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    told = [0]

    def report(steps: int) -> None:  # under vmap, called once per seed: report once
        if steps <= told[0]:
            return
        told[0] = steps
        wall = time.perf_counter() - t0
        log(f"{agent} {config.scenario}: {steps:,} of {config.total_steps:,} env steps per "
            f"seed ({config.num_seeds} seeds, {wall:.0f} s)")

    ts = make_train(config, report)(jax.random.PRNGKey(seed))
    jax.block_until_ready(ts)
    train_wall = time.perf_counter() - t0
    actors = module.actors_of(jax.device_get(ts), config)
    cfg = config.to_dict()
    steps = int(np.max(ts.global_step))
    ckpt.save(out / "policy.ckpt", actors,
              {"kind": "policy", "config": cfg, "scenario": config.scenario, "agent": agent,
               "hybridhrl": __version__, "env_steps_per_seed": steps})
    seeds = range(config.num_seeds if final_eval else 0)
    results = seed_evaluations(out, config.scenario, (policy_of(cfg, ckpt.seed_slice(
        actors, s, s + 1)) for s in seeds), agent, test_cases)
    summary = {"config": cfg, "finished": True, "wall_s": time.perf_counter() - t0,
               "train_wall_s": train_wall, "env_steps_per_seed": steps,
               "env_steps_per_s": steps * config.num_seeds / train_wall}
    if results:
        summary["final_eval"] = aggregate_evals(results)
    atomic_write_json(out / "summary.json", summary)
    summary["state"] = ts  # rejax's train state of every seed (not in summary.json)
    return summary
