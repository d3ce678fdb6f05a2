"""The peer learner: rejax's PPO on the behavior level, trained through the gymnax adapter.

    config = ppo_preset("paper", "left_turn", num_seeds=5)
    summary = run_ppo(config, "runs/lt_ppo")       # policy.ckpt, eval*.json, summary.json

What a user of the JAX RL libraries would try first (`hybridhrl.env.gymnax`, the behavior
level: one of two options each 0.1 s step, the options' controllers drive, the env's scalar
default reward, the adapter's default for that level), in the world our agents train in
(`TRAIN_WORLD`: a forced brake ends the training episode as a collision, the `paper`
preset's override), with one fixed budget per seed and rejax's PPO defaults except the
rollout's size (`PPOConfig`). All seeds train
side by side in one compiled program (`jax.vmap` over their keys). The shipped policy of a
seed is its last actor, greedy (`agents.ppo.PPOPolicy`); it is evaluated by the project's
harness on the test cases, as every other method. No validation-based selection: this is the
library used as it comes.

Needs the `rl` extra (`pip install 'hybridhrl[rl]'`: gymnax and rejax).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl import __version__
from hybridhrl._io import atomic_write_json
from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.ppo import ACTIVATIONS, AGENT, PPOActor, policy_of
from hybridhrl.env.gym_registration import ENV_IDS
from hybridhrl.evaluate.harness import evaluate_policy
from hybridhrl.evaluate.seeds import NUM_TEST_CASES
from hybridhrl.scenarios.base import SCENARIO_NAMES
from hybridhrl.train.driver import aggregate_evals

TRAIN_WORLD = {"forced_brake_is_collision": True}  # the agents' training world (paper.json)
PROGRESS_POINTS = 20  # progress reports per run (at most)
# Env steps per seed of each preset (the paper preset's: 20 x 2^20, the 20M).
PRESET_STEPS = {"smoke": 2**15, "quick": 2**21, "paper": 20 * 2**20}
SMOKE_ROLLOUT = {"num_envs": 32, "num_steps": 32, "num_minibatches": 2, "num_epochs": 2,
                 "hidden": (16,)}  # the smoke preset's small program (short compiles)


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """One PPO run. Static (shape-fixing): num_seeds, num_envs, num_steps, num_minibatches,
    num_epochs, hidden, activation, total_steps. The rest are numbers of the algorithm
    (rejax's defaults: learning rate 3e-4, clip 0.2, GAE lambda 0.95, entropy 0.01, value
    0.5, gamma 0.99, no gradient clipping).

    total_steps: env steps per seed, a multiple of num_envs x num_steps (one iteration).
    num_envs x num_steps: the rollout of one iteration, split into num_minibatches for each
      of num_epochs passes.
    """

    scenario: str
    num_seeds: int = 1
    total_steps: int = PRESET_STEPS["paper"]
    num_envs: int = 512
    num_steps: int = 32
    num_minibatches: int = 4
    num_epochs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = math.inf
    hidden: tuple = (64, 64)
    activation: str = "swish"
    env_overrides: dict = dataclasses.field(default_factory=lambda: dict(TRAIN_WORLD))

    def __post_init__(self):
        o = "PPOConfig"
        if self.scenario not in SCENARIO_NAMES:
            raise ValueError(f"{o}.scenario = {self.scenario!r} must be one of "
                             f"{sorted(SCENARIO_NAMES)}")
        for name in ("num_seeds", "total_steps", "num_envs", "num_steps", "num_minibatches",
                     "num_epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{o}.{name} = {v!r} must be an integer >= 1")
        if (self.num_envs * self.num_steps) % self.num_minibatches:
            raise ValueError(f"{o}.num_minibatches = {self.num_minibatches} must divide "
                             f"num_envs x num_steps = {self.num_envs * self.num_steps}")
        if self.total_steps % self.iteration_steps:
            raise ValueError(f"{o}.total_steps = {self.total_steps} must be a multiple of "
                             f"num_envs x num_steps = {self.iteration_steps}")
        for name in ("learning_rate", "gamma", "gae_lambda", "clip_eps", "ent_coef", "vf_coef",
                     "max_grad_norm"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not v >= 0 \
                    or (name != "max_grad_norm" and not math.isfinite(v)):
                raise ValueError(f"{o}.{name} = {v!r} must be a finite number >= 0")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"{o}.activation = {self.activation!r} must be one of "
                             f"{sorted(ACTIVATIONS)}")
        hidden = tuple(self.hidden)
        if not hidden or not all(isinstance(h, int) and h >= 1 for h in hidden):
            raise ValueError(f"{o}.hidden = {self.hidden!r} must be a list of integers >= 1")
        object.__setattr__(self, "hidden", hidden)
        object.__setattr__(self, "env_overrides", dict(self.env_overrides))

    @property
    def iteration_steps(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def iterations_per_report(self) -> int:
        """Iterations between progress reports: the largest divisor of the run's iterations
        that gives at most PROGRESS_POINTS reports."""
        n = self.total_steps // self.iteration_steps
        return min(d for d in range(1, n + 1) if n % d == 0 and n // d <= PROGRESS_POINTS)

    def to_dict(self) -> dict:
        """The config as a checkpoint header holds it (with what a policy loads by:
        agent, observation, network)."""
        d = dataclasses.asdict(self)
        hidden, activation = d.pop("hidden"), d.pop("activation")
        d["max_grad_norm"] = None if math.isinf(self.max_grad_norm) else self.max_grad_norm
        return {"agent": AGENT, "observation": "paper", "action_level": "behavior",
                "network": {"hidden": list(hidden), "activation": activation}, **d}


def from_dict(d: dict) -> PPOConfig:
    """The PPOConfig of `to_dict`'s output (ValueError naming an unknown field)."""
    d = dict(d)
    for key, value in (("agent", AGENT), ("observation", "paper"), ("action_level", "behavior")):
        if d.pop(key, value) != value:
            raise ValueError(f"PPOConfig: {key} must be {value!r}")
    net = dict(d.pop("network", {}))
    d["hidden"], d["activation"] = net.pop("hidden", (64, 64)), net.pop("activation", "swish")
    if net:
        raise ValueError(f"PPOConfig: unknown field 'network.{next(iter(net))}'")
    known = {f.name for f in dataclasses.fields(PPOConfig)}
    unknown = [k for k in d if k not in known]
    if unknown:
        raise ValueError(f"PPOConfig: unknown field {unknown[0]!r}")
    if d.get("max_grad_norm", 0.0) is None:
        d["max_grad_norm"] = math.inf
    d["hidden"] = tuple(d["hidden"])
    return PPOConfig(**d)


def ppo_preset(preset: str, scenario: str, num_seeds: int = 1) -> PPOConfig:
    """The PPO run of a reproduction preset: its budget (PRESET_STEPS), and for `smoke` a
    small rollout and network."""
    if preset not in PRESET_STEPS:
        raise ValueError(f"preset = {preset!r} must be one of {', '.join(PRESET_STEPS)}")
    small = SMOKE_ROLLOUT if preset == "smoke" else {}
    return PPOConfig(scenario=scenario, num_seeds=num_seeds, total_steps=PRESET_STEPS[preset],
                     **small)


def make_algo(config: PPOConfig, report: Callable | None = None):
    """rejax's PPO for `config` on the behavior level of the training world. `report(steps)`
    (a host callback) is told the env steps done per seed at each progress point."""
    import rejax

    from hybridhrl.env import gymnax as hgx

    env_id = next(i for i, s in ENV_IDS.items() if s == config.scenario)
    env, env_params = hgx.make(env_id, action_level="behavior", **config.env_overrides)
    c = config

    def on_progress(algo, ts, rng):
        del algo, rng
        if report is not None:
            jax.debug.callback(lambda s: report(int(np.max(s))), ts.global_step)
        return jnp.zeros(())

    algo = rejax.PPO.create(
        env=env, env_params=env_params, total_timesteps=c.total_steps,
        eval_freq=c.iteration_steps * c.iterations_per_report, skip_initial_evaluation=True,
        num_envs=c.num_envs, num_steps=c.num_steps, num_minibatches=c.num_minibatches,
        num_epochs=c.num_epochs, learning_rate=c.learning_rate, gamma=c.gamma,
        gae_lambda=c.gae_lambda, clip_eps=c.clip_eps, ent_coef=c.ent_coef, vf_coef=c.vf_coef,
        max_grad_norm=c.max_grad_norm,
        agent_kwargs={"hidden_layer_sizes": c.hidden, "activation": c.activation})
    return algo.replace(eval_callback=on_progress)


def make_train(config: PPOConfig, report: Callable | None = None):
    """A jitted `train(key) -> rejax train state` of all `num_seeds` seeds (leaves (S, ...));
    seed i trains from `jax.random.split(key, S)[i]`."""
    algo = make_algo(config, report)

    def train(key):
        ts, _ = jax.vmap(algo.train)(jax.random.split(key, config.num_seeds))
        return ts

    return jax.jit(train)


def actors_of(actor_params, activation: str) -> PPOActor:
    """rejax's DiscretePolicy parameters (flax: features/Dense_i, action_logits; any leading
    seed axes) as a `PPOActor`."""
    p = actor_params["params"]
    dense = [p["features"][f"Dense_{i}"] for i in range(len(p["features"]))] + \
        [p["action_logits"]]
    return PPOActor(kernels=tuple(d["kernel"] for d in dense),
                    biases=tuple(d["bias"] for d in dense), activation=activation)


def run_ppo(config: PPOConfig, out_dir, *, seed: int = 0, test_cases: int = NUM_TEST_CASES,
            final_eval: bool = True, log: Callable[[str], object] = print) -> dict:
    """Train every seed, write DIR/policy.ckpt (all seeds' actors), DIR/eval_seed{i}.json
    and eval.json (with `final_eval`: the harness on the test cases) and DIR/summary.json;
    returns the summary with rejax's train state under "state". `log` gets one line per
    progress point."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    told = [0]

    def report(steps: int) -> None:  # under vmap, called once per seed: report once
        if steps <= told[0]:
            return
        told[0] = steps
        wall = time.perf_counter() - t0
        log(f"ppo {config.scenario}: {steps:,} of {config.total_steps:,} env steps per seed "
            f"({config.num_seeds} seeds, {wall:.0f} s)")

    ts = make_train(config, report)(jax.random.PRNGKey(seed))
    jax.block_until_ready(ts)
    train_wall = time.perf_counter() - t0
    actors = actors_of(jax.device_get(ts.actor_ts.params), config.activation)
    cfg = config.to_dict()
    ckpt.save(out / "policy.ckpt", actors,
              {"kind": "policy", "config": cfg, "scenario": config.scenario, "agent": AGENT,
               "hybridhrl": __version__, "env_steps_per_seed": int(np.max(ts.global_step))})
    results = []
    for s in range(config.num_seeds if final_eval else 0):
        one = ckpt.seed_slice(actors, s, s + 1)
        res = evaluate_policy(config.scenario, policy_of(cfg, one), policy_name=AGENT,
                              episodes=test_cases, chunk=min(250, test_cases))
        res.pop("records", None)
        res["train_seed"] = s
        atomic_write_json(out / f"eval_seed{s}.json", res)
        results.append(res)
    steps = int(np.max(ts.global_step))
    summary = {"config": cfg, "finished": True, "wall_s": time.perf_counter() - t0,
               "train_wall_s": train_wall, "env_steps_per_seed": steps,
               "env_steps_per_s": steps * config.num_seeds / train_wall}
    if results:
        atomic_write_json(out / "eval.json", results[0])
        summary["final_eval"] = aggregate_evals(results)
    atomic_write_json(out / "summary.json", summary)
    summary["state"] = ts  # rejax's train state of every seed (not in summary.json)
    return summary
