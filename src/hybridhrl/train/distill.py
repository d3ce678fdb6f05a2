"""The distilled planner's training: the look-ahead's risk of GO, learned by DAgger.

    config = preset_config("paper", num_seeds=1)             # or DistillConfig(...)
    summary = run_distill(config, "runs/lt_distill")         # policy.ckpt, eval*.json, ...

A departure of ours, not the paper's algorithm (docs/experiments.md, "Distilling the
look-ahead's GO into the agent's observation"). The HybridHRL behavior layer learns Q(s, GO)
from one return of the options it chose; here the behavior decision learns from a dense,
simulated label instead: at every decision state, the share of `futures` sampled futures
(every background driver's hidden traits redrawn, `agents.lookahead`) in which driving the GO
plan from that state fails (a collision, leaving the road, a forced brake). The simulator is
the model in training only; the shipped policy (`agents.distilled.DistilledPolicy`) sees its
observation alone.

Per seed, in rounds:
  0. the look-ahead drives `teacher_episodes` training cases; its decision states before it
     commits are labelled (fresh futures);
  r. the network (an MLP, sigmoid output) is fitted to every label so far (soft-label
     cross-entropy, Adam), its threshold `tau` chosen from `taus` by safe success on
     `tune_episodes` tuning cases; unless it is the last round, the student then drives
     `dagger_episodes` fresh training cases and at most `dagger_max` of its decision states
     (GO ones included: it may give a GO up) are labelled and added (DAgger).
The shipped policy of a seed is the last round's network and threshold; the final
evaluation is the harness on the test cases, as for every other method.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from hybridhrl import __version__
from hybridhrl._checks import check_choice
from hybridhrl._io import atomic_write_json
from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.distilled import (
    AGENT,
    DistilledNets,
    DistilledPolicy,
    check_scenario,
    policy_of,
)
from hybridhrl.agents.lookahead import LookaheadPlanner
from hybridhrl.agents.ppo import PPOActor
from hybridhrl.control.options import CONSERVATIVE
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.observation import observation_size
from hybridhrl.env.params import OBSERVATION_MODES, default_params
from hybridhrl.evaluate.metrics import summarize
from hybridhrl.evaluate.rollout import case_keys, probe_rollout, rollout
from hybridhrl.evaluate.seeds import NUM_TEST_CASES, TUNE_SEED
from hybridhrl.scenarios.base import layout_of
from hybridhrl.train.driver import aggregate_evals, seed_evaluations

INTEGERS = ("num_seeds", "teacher_episodes", "rounds", "dagger_episodes", "dagger_max",
            "futures", "fit_steps", "batch_size", "tune_episodes", "chunk")


@dataclasses.dataclass(frozen=True)
class DistillConfig:
    """One distilled run. Static (shape-fixing): every integer field and `hidden`.

    teacher_episodes: training cases the look-ahead drives in round 0.
    rounds: fit-and-tune rounds (DAgger between them); dagger_episodes and dagger_max: the
      student's training cases per DAgger round and the most decision states labelled of them.
    futures, horizon [s]: the sampled futures of one label and their length.
    hidden, fit_steps, batch_size, learning_rate: the MLP (ReLU) and its fit in each round.
    taus: the thresholds tried on the predicted risk; tune_episodes: tuning cases per tau.
    chunk: episodes (and labels) per compiled call (a memory bound).
    """

    agent: ClassVar[str] = AGENT

    scenario: str = "left_turn"
    num_seeds: int = 1
    observation: str = "conflict_time"
    teacher_episodes: int = 500
    rounds: int = 4
    dagger_episodes: int = 200
    dagger_max: int = 6000
    futures: int = 16
    horizon: float = 10.0
    hidden: tuple = (128, 128)
    fit_steps: int = 4000
    batch_size: int = 512
    learning_rate: float = 1e-3
    taus: tuple = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    tune_episodes: int = 200
    chunk: int = 100

    def __post_init__(self):
        o = type(self).__name__
        check_scenario(self.scenario, o)
        check_choice(o, "observation", self.observation, OBSERVATION_MODES)
        for name in INTEGERS:
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{o}.{name} = {v!r} must be an integer >= 1")
        for name, lo in (("horizon", 0.1), ("learning_rate", 0.0)):
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not lo < v < 1e3:
                raise ValueError(f"{o}.{name} = {v!r} must be a number in ({lo}, 1000)")
        for name, ok in (("hidden", lambda h: isinstance(h, int) and not isinstance(h, bool)
                          and h >= 1),
                         ("taus", lambda t: isinstance(t, int | float)
                          and not isinstance(t, bool) and 0 <= t <= 1)):
            v = getattr(self, name)
            if isinstance(v, str) or not hasattr(v, "__len__") or not v or not all(map(ok, v)):
                raise ValueError(f"{o}.{name} = {v!r} must be a non-empty list of "
                                 + ("integers >= 1" if name == "hidden" else "numbers in [0, 1]"))
            object.__setattr__(self, name, tuple(v))

    def to_dict(self) -> dict:
        """The config as a checkpoint header holds it (with what a policy loads by)."""
        d = dataclasses.asdict(self)
        d["taus"] = list(self.taus)
        hidden = list(d.pop("hidden"))
        return {"agent": AGENT, "action_level": "behavior",
                "network": {"hidden": hidden, "activation": "relu", "layer_norm": False}, **d}


# The presets: `paper` is the measured configuration (docs/experiments.md), `quick` about a
# tenth of its labels, `smoke` a tiny program for the tests and the smoke report.
PRESETS = {
    "paper": {},
    "quick": {"teacher_episodes": 100, "rounds": 3, "dagger_episodes": 100,
              "dagger_max": 3000, "fit_steps": 2000, "tune_episodes": 100},
    "smoke": {"teacher_episodes": 4, "rounds": 2, "dagger_episodes": 4, "dagger_max": 64,
              "futures": 2, "horizon": 3.0, "hidden": (16,), "fit_steps": 20,
              "batch_size": 32, "taus": (0.2, 0.6), "tune_episodes": 4, "chunk": 4},
}


def preset_config(preset: str, num_seeds: int = 1, **overrides) -> DistillConfig:
    """The distilled run of `preset` (one of PRESETS) with `overrides` (config fields)."""
    if preset not in PRESETS:
        raise ValueError(f"preset = {preset!r} must be one of {', '.join(PRESETS)}")
    return DistillConfig(**{**PRESETS[preset], "num_seeds": num_seeds, **overrides})


def config_from_dict(d: dict) -> DistillConfig:
    """The config of a distilled run's header config (`to_dict`'s output); ValueError naming
    an unknown or inconsistent field."""
    d = dict(d)
    for key, value in (("agent", AGENT), ("action_level", "behavior")):
        if d.pop(key, value) != value:
            raise ValueError(f"DistillConfig: {key} must be {value!r}")
    net = dict(d.pop("network", {}))
    for key, value in (("activation", "relu"), ("layer_norm", False)):
        if net.pop(key, value) != value:
            raise ValueError(f"DistillConfig: network.{key} must be {value!r}")
    if "hidden" in net:
        d["hidden"] = net.pop("hidden")
    if net:
        raise ValueError(f"DistillConfig: unknown field 'network.{next(iter(net))}'")
    known = {f.name for f in dataclasses.fields(DistillConfig)}
    unknown = [k for k in d if k not in known]
    if unknown:
        raise ValueError(f"DistillConfig: unknown field {unknown[0]!r}")
    return DistillConfig(**d)


class World(eqx.Module):
    """The scenario's evaluation world with the student's observation, and the teacher."""

    env: IntersectionEnv = eqx.field(static=True)
    params: object
    teacher: LookaheadPlanner

    @staticmethod
    def of(config: DistillConfig) -> World:
        return World(env=IntersectionEnv(config.scenario, observation=config.observation),
                     params=default_params(config.scenario),
                     teacher=LookaheadPlanner(config.scenario, futures=config.futures,
                                              horizon=config.horizon))


def _probe(state, out, new_state, info):
    """Recorded at every step (module-level: one rollout compile serves every round)."""
    del new_state, info
    return dict(state=state, option=out.option)


def decision_states(world: World, policy, keys, *, all_decisions: bool, chunk: int,
                    progress: Callable | None = None):
    """(env states at `policy`'s decisions, stacked (N, ...); its EpisodeRecord (E,)) on the
    cases `keys`: every decision, or with `all_decisions` False those before it first took
    the proactive option (the look-ahead's, before its commit). `progress(done, E)` is told
    before each chunk of episodes but the first."""
    states, recs = [], []
    for i in range(0, keys.shape[0], chunk):
        if progress is not None and i:
            progress(i, keys.shape[0])
        rec, pr, alive = probe_rollout(world.env, policy, world.params, keys[i:i + chunk],
                                       _probe, chunk=chunk)
        opt, alive = np.asarray(pr["option"]), np.asarray(alive)
        t = np.arange(opt.shape[1])[None, :]
        keep = alive & (t % policy.decision_every == 0)
        if not all_decisions:
            before = np.concatenate([np.full_like(opt[:, :1], CONSERVATIVE), opt[:, :-1]], 1)
            keep &= np.cumsum(before != CONSERVATIVE, axis=1) == 0
        states.append(jax.tree_util.tree_map(lambda a, m=keep: np.asarray(a)[m], pr["state"]))
        recs.append(jax.tree_util.tree_map(np.asarray, rec))
    cat = lambda *a: np.concatenate(a)  # noqa: E731
    return jax.tree_util.tree_map(cat, *states), jax.tree_util.tree_map(cat, *recs)


@eqx.filter_jit
def _risk_batch(world: World, keys, states):
    return jax.vmap(lambda k, s: world.teacher.risk(k, s, world.params))(keys, states)


@eqx.filter_jit
def _observe_batch(world: World, states):
    layout = layout_of(world.params)
    return jax.vmap(lambda s: world.env.observe(layout, s, world.params)[0])(states)


def label(world: World, states, key, chunk: int, progress: Callable | None = None):
    """(observations (N, D), the teacher's risk of GO at each of `states` (N,)): fresh futures
    per state, `chunk` states per call (the last padded: one compile). `progress(done, N)` is
    told after each call."""
    n = jax.tree_util.tree_leaves(states)[0].shape[0]
    obs, risk = [], []
    for i in range(0, n, chunk):
        if progress is not None and i:
            progress(i, n)
        m = min(chunk, n - i)
        part = jax.tree_util.tree_map(
            lambda a, i=i, m=m: jnp.concatenate([a[i:i + m], jnp.repeat(a[i + m - 1:i + m],
                                                                         chunk - m, 0)]),
            states)
        keys = jax.random.split(jax.random.fold_in(key, i), chunk)
        risk.append(np.asarray(_risk_batch(world, keys, part))[:m])
        obs.append(np.asarray(_observe_batch(world, part))[:m])
    return np.concatenate(obs), np.concatenate(risk)


def new_actor(config: DistillConfig, key) -> PPOActor:
    """A freshly initialised network (LeCun-uniform kernels as equinox's Linear, zero
    biases): observation -> (1,) logit."""
    sizes = (observation_size(config.observation), *config.hidden, 1)
    keys = jax.random.split(key, len(sizes) - 1)
    kernels = tuple(jax.random.uniform(k, (a, b), minval=-1.0, maxval=1.0) / np.sqrt(a)
                    for k, a, b in zip(keys, sizes[:-1], sizes[1:], strict=True))
    return PPOActor(kernels=kernels, biases=tuple(jnp.zeros((b,)) for b in sizes[1:]),
                    activation="relu")


@eqx.filter_jit
def fit(actor: PPOActor, X, y, key, steps: int, batch_size: int, learning_rate):
    """(`actor` after `steps` Adam steps on the soft-label cross-entropy of sigmoid(actor(x))
    against the risk `y` (N,) over minibatches of `batch_size` drawn from X (N, D), the last
    minibatch's loss). One compiled program per data size."""
    opt = optax.adam(learning_rate)

    def loss(a, xb, yb):
        return jnp.mean(optax.sigmoid_binary_cross_entropy(jax.vmap(a)(xb)[:, 0], yb))

    def step(carry, k):
        a, opt_state = carry
        idx = jax.random.randint(k, (batch_size,), 0, X.shape[0])
        value, grad = eqx.filter_value_and_grad(loss)(a, X[idx], y[idx])
        upd, opt_state = opt.update(grad, opt_state, a)
        return (eqx.apply_updates(a, upd), opt_state), value

    (actor, _), values = jax.lax.scan(step, (actor, opt.init(actor)),
                                      jax.random.split(key, steps))
    return actor, values[-1]


def scores(rec) -> dict:
    """The headline metrics of records `rec` (E,)."""
    s = summarize(rec)
    return {k: float(s[k]) for k in ("success", "collision", "forced_brake", "safe_success",
                                     "comfortable")}


def tune(world: World, config: DistillConfig, actor: PPOActor) -> tuple[float, dict]:
    """(the tau of `config.taus` with the highest safe success on the tuning cases, the
    first of equals; safe success per tau)."""
    keys = case_keys(seed=TUNE_SEED, episodes=config.tune_episodes)
    safe = {}
    for tau in config.taus:
        policy = DistilledPolicy(actor=actor, tau=jnp.float32(tau),
                                 observation=config.observation)
        rec, _ = rollout(world.env, policy, world.params, keys, chunk=config.chunk)
        safe[tau] = scores(rec)["safe_success"]
    return max(config.taus, key=safe.get), safe


def train_seed_run(world: World, config: DistillConfig, key, log: Callable) -> dict:
    """One seed's rounds (the module docstring) from `key`: {"actor", "tau", "rounds" (one
    line of figures per round), "labels"}."""
    k_cases, k_init, k_fit, k_label = jax.random.split(key, 4)
    t0 = time.perf_counter()

    def progress(what: str) -> Callable[[int, int], None]:
        """A phase's progress line about every 20 % (phases of 5 chunks or more)."""
        told = [0]  # the fifth of the phase last reported

        def tell(done: int, total: int) -> None:
            fifth = 5 * done // total
            if total >= 5 * config.chunk and fifth > told[0]:
                told[0] = fifth
                log(f"    {what}: {done} of {total} [{time.perf_counter() - t0:.0f} s]")

        return tell

    def cases(r, n):  # the training cases of round r (never the test or tuning cases)
        root = jax.random.fold_in(k_cases, r)
        return jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(n))

    states, rec = decision_states(world, world.teacher, cases(0, config.teacher_episodes),
                                  all_decisions=False, chunk=config.chunk,
                                  progress=progress("teacher's cases"))
    log(f"  teacher on {config.teacher_episodes} training cases: safe success "
        f"{scores(rec)['safe_success']:.3f}; labelling its {len(states.ego.x)} decisions "
        f"[{time.perf_counter() - t0:.0f} s]")
    X, y = label(world, states, jax.random.fold_in(k_label, 0), config.chunk,
                 progress("labels"))
    actor, rounds = new_actor(config, k_init), []
    for r in range(1, config.rounds + 1):
        actor, loss = fit(actor, jnp.asarray(X), jnp.asarray(y), jax.random.fold_in(k_fit, r),
                          config.fit_steps, config.batch_size, config.learning_rate)
        tau, safe = tune(world, config, actor)
        rounds.append({"round": r, "labels": len(y), "loss": float(loss), "tau": tau,
                       "tune_safe_success": {str(t): v for t, v in safe.items()}})
        log(f"  round {r}: {len(y)} labels, loss {float(loss):.4f}, tau {tau} (tuning safe "
            f"success {safe[tau]:.3f}) [{time.perf_counter() - t0:.0f} s]")
        if r == config.rounds:
            break
        student = DistilledPolicy(actor=actor, tau=jnp.float32(tau),
                                  observation=config.observation)
        new, _ = decision_states(world, student, cases(r, config.dagger_episodes),
                                 all_decisions=True, chunk=config.chunk,
                                 progress=progress("student's cases"))
        n = len(new.ego.x)
        pick = np.asarray(jax.random.permutation(jax.random.fold_in(k_cases, 10_000 + r), n))
        new = jax.tree_util.tree_map(lambda a, p=pick[:config.dagger_max]: a[p], new)
        X_new, y_new = label(world, new, jax.random.fold_in(k_label, r), config.chunk,
                             progress("labels"))
        X, y = np.concatenate([X, X_new]), np.concatenate([y, y_new])
    return {"actor": actor, "tau": tau, "rounds": rounds, "labels": len(y)}


def run_distill(config: DistillConfig, out_dir, *, seed: int = 0,
                test_cases: int = NUM_TEST_CASES, final_eval: bool = True,
                log: Callable[[str], object] = print) -> dict:
    """Train every seed (seed i from fold_in(PRNGKey(seed), i)), write DIR/policy.ckpt (every
    seed's network and threshold), DIR/eval_seed{i}.json and eval.json (with `final_eval`:
    the harness on the test cases) and DIR/summary.json; returns the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    world = World.of(config)
    runs = []
    for s in range(config.num_seeds):
        log(f"distill {config.scenario}: seed {s + 1} of {config.num_seeds} "
            f"({time.perf_counter() - t0:.0f} s)")
        runs.append(train_seed_run(world, config, jax.random.fold_in(jax.random.PRNGKey(seed),
                                                                     s), log))
    train_wall = time.perf_counter() - t0
    stack = lambda *a: jnp.stack(a)  # noqa: E731
    nets = DistilledNets(actor=jax.tree_util.tree_map(stack, *[r["actor"] for r in runs]),
                         tau=jnp.asarray([r["tau"] for r in runs], jnp.float32))
    cfg = config.to_dict()
    ckpt.save(out / "policy.ckpt", nets, {"kind": "policy", "config": cfg,
                                          "scenario": config.scenario, "agent": AGENT,
                                          "hybridhrl": __version__})
    seeds = range(config.num_seeds if final_eval else 0)
    results = seed_evaluations(out, config.scenario, (policy_of(cfg, ckpt.seed_slice(
        nets, s, s + 1)) for s in seeds), AGENT, test_cases)
    summary = {"config": cfg, "finished": True, "wall_s": time.perf_counter() - t0,
               "train_wall_s": train_wall,
               "seeds": [{k: r[k] for k in ("tau", "rounds", "labels")} for r in runs]}
    if results:
        summary["final_eval"] = aggregate_evals(results)
    atomic_write_json(out / "summary.json", summary)
    return summary
