"""The compiled training loop: `make_train(config)` returns the run's pure functions.

    program = make_train(config)
    state = program.init(seed_keys(seed, config.num_seeds))     # (S, ...) per seed
    state, metrics = program.chunk(state)                        # `chunk_steps` iterations
    state, metrics = program.train(keys)                         # the whole run, one call

One iteration steps the B environments of a seed once (AutoReset), stores the B transitions,
records the finished episodes for the exploration schedule and runs `updates_per_step`
Double DQN updates. Two buffers: the step replay (one entry per env step) trains the lower
layers; the option replay (one entry per finished option: start state, option, summed
reward, end state) trains the behavior layer, so its batches are all option transitions. A
chunk is `chunk_steps` iterations in one `lax.scan`; seeds are `vmap`ped over the whole
chunk. The Python driver (`train.driver`) loops over chunks for progress, logs, validation
and checkpoints.

Targets (per network, each with its own reward, paper eq. 3-4):
  behavior    Y^b = sum of the option's N step rewards r^b + gamma (1 - term)
                    Q^b'(s', argmax Q^b(s'))   (eq. 4: undiscounted inside the option, one
                    gamma per behavior decision; s' is the state where the option ended)
              or, with option_sequence L > 1, Peng's Q(lambda) along runs of L consecutive
              options of one env (the replay's `Links`): G_t = r_t + gamma (1 - term)
              ((1 - lambda) Q^b'(s', argmax Q^b(s')) + lambda G_{t+1}), cut at episode ends
  throttle    Y^t = r^t + gamma (1 - term) Q^t'(s', b', argmax Q^t(s', b')), with b' the
                    online greedy option at s', also while an option is held (likewise
                    steering; three-layer trajectory with r^p)
  commit      (left turn, `network.commit`) after GO every argmax over options above is
              GO's: a committed GO is never left
  flat DDQN   Y   = r + gamma (1 - term) Q'(s', argmax Q(s'))
Truncation (reaching max_steps) is not termination: its target bootstraps.

Each architecture (`agents.hybrid2`, `agents.hybrid3`, `agents.ddqn`) says which layers it has
and how the rule or epsilon-greedy exploration acts in its action space; nothing here branches
on the architecture's name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import optax

from hybridhrl.agents.learned import LearnedPolicy, architecture, init_networks, spec_from_config
from hybridhrl.agents.rule import RulePolicy, RuleThresholds, tuned_thresholds
from hybridhrl.agents.spec import (
    AgentSpec,
    ExplorationNoise,
    greedy_option,
    hold_option,
    mask_options,
)
from hybridhrl.control.pid import ControllerParams
from hybridhrl.env import AutoReset, IntersectionEnv, default_params
from hybridhrl.env.params import EnvParams
from hybridhrl.env.rewards import OUTCOMES, hybrid_reward, trajectory_reward
from hybridhrl.evaluate.rollout import EpisodeRecord, case_keys, episode_batch
from hybridhrl.train import exploration as ex
from hybridhrl.train.config import TrainConfig
from hybridhrl.train.losses import double_q_learning, huber_loss, q_lambda_learning
from hybridhrl.train.replay import (
    Links,
    Replay,
    add_batch,
    add_linked,
    add_where,
    init_links,
    init_replay,
    sample,
    sample_sequences,
)

LAYER_KEYS = ("r_behavior", "r_throttle", "r_steering", "r_trajectory")
# Per-layer learning statistics of the chunk metrics (`layer_stats`, `reduce_chunk`): the
# Huber loss, mean and largest |Q|, mean |TD error|; suffixed with the layer (`loss_b`, ...).
LEARNING_STATS = ("loss", "qabs_", "qmax_", "td_")


class Transition(eqx.Module):
    """One env step as the lower layers (and the flat DDQN) learn from it; shapes (...)."""

    obs: jnp.ndarray  # (..., D) observation where the step was taken
    option: jnp.ndarray  # int32 behavior option in force (0 for the flat DDQN)
    throttle: jnp.ndarray  # int32 throttle bin (two-layer, DDQN)
    steer: jnp.ndarray  # int32 steering bin (two-layer, DDQN)
    waypoint: jnp.ndarray  # int32 waypoint index (three-layer)
    r_b: jnp.ndarray  # scaled behavior reward of this step
    r_t: jnp.ndarray  # scaled throttle reward
    r_s: jnp.ndarray  # scaled steering reward
    r_p: jnp.ndarray  # scaled trajectory reward (three-layer)
    r: jnp.ndarray  # scaled scalar env reward (flat DDQN)
    next_obs: jnp.ndarray  # (..., D) observation after the step (the episode's last if it ended)
    terminated: jnp.ndarray  # float32 1 on a true termination (not on truncation)


class OptionTransition(eqx.Module):
    """One finished behavior option (paper eq. 4); shapes (...)."""

    obs: jnp.ndarray  # (..., D) observation where the option was chosen
    option: jnp.ndarray  # int32 the option
    reward: jnp.ndarray  # scaled behavior reward summed (undiscounted) over its steps
    discount: jnp.ndarray  # gamma, 0 when the option ended in a termination
    next_obs: jnp.ndarray  # (..., D) observation where it ended


class Slots(eqx.Module):
    """Per-environment rollout state (leading axis B)."""

    env_state: eqx.Module
    obs: jnp.ndarray  # (B, D)
    held: jnp.ndarray  # (B,) int32 option being held
    left: jnp.ndarray  # (B,) int32 steps the option is still held
    rule_state: eqx.Module  # rule baseline's own state (lane-change hold)
    explore: jnp.ndarray  # (B,) bool, this episode explores (heuristic agents)
    ep_return: jnp.ndarray  # (B,) scalar env reward summed over the episode
    ep_layers: jnp.ndarray  # (B, 4) behavior, throttle, steering, trajectory rewards summed
    ep_len: jnp.ndarray  # (B,) int32
    b_obs: jnp.ndarray  # (B, D) state where the held option started
    b_acc: jnp.ndarray  # (B,) behavior reward summed since then (eq. 4)
    b_disc: jnp.ndarray  # (B,) bootstrap discount of the option's target (gamma)


class TrainState(eqx.Module):
    nets: eqx.Module
    target: eqx.Module
    opt_state: tuple
    replay: Replay  # one Transition per env step (lower layers, flat DDQN)
    option_replay: Replay  # one OptionTransition per finished option (behavior layer)
    option_links: Links | None  # each env's options chained in order (option_sequence > 1)
    slots: Slots
    explore: ex.ExploreState
    key: jnp.ndarray
    step: jnp.ndarray  # int32 iterations done
    updates: jnp.ndarray  # int32 gradient updates done


@dataclasses.dataclass(frozen=True)
class TrainProgram:
    """The pure functions of one training run and the static facts they close over.

    init: keys (S, 2) -> TrainState with leaves (S, ...).
    chunk: TrainState -> (TrainState, metrics (S,) summed over `chunk_steps` iterations).
    train: keys (S, 2) -> (final TrainState, metrics with leaves (num_chunks, S)).
    update: (keys (S, 2), TrainState) -> (TrainState, losses (S,)): one Double DQN update
      per seed, as an iteration runs `updates_per_step` of them (benchmarks time it alone).
    validate: (networks (S, ...), case keys (E, 2)) -> EpisodeRecord (S, E): the greedy
      policies on held-out cases, under the evaluation reward weights.
    """

    config: TrainConfig
    env: IntersectionEnv
    env_params: EnvParams
    eval_params: EnvParams
    spec: AgentSpec
    thresholds: RuleThresholds
    ctrl: ControllerParams
    init: Callable
    chunk: Callable
    train: Callable
    update: Callable
    validate: Callable

    def policy(self, nets) -> LearnedPolicy:
        """The greedy policy of one seed's networks."""
        return LearnedPolicy(nets=nets, spec=self.spec, name=self.config.agent,
                             observation=self.config.observation)


def agent_spec(config: TrainConfig) -> AgentSpec:
    return spec_from_config(config.to_dict())


def eval_params_of(config: TrainConfig, env_params: EnvParams) -> EnvParams:
    """Evaluation world: the training params with the default reward weights and forced
    brakes counted apart from collisions (both shape training only, so evaluation metrics and
    rewards compare with the rule's)."""
    return dataclasses.replace(env_params, reward=default_params(config.scenario).reward,
                               forced_brake_is_collision=False)


def _select(tree_a, tree_b, pred):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), tree_a, tree_b)


def make_train(config: TrainConfig) -> TrainProgram:
    """The training program of `config`: jitted pure functions (nothing is cached between
    calls; build it once per run)."""
    c = config
    e = c.exploration
    env = IntersectionEnv(c.scenario, observation=c.observation)
    auto_env = AutoReset(env)
    params = c.env_params()
    spec = agent_spec(c)
    arch = architecture(spec)
    thresholds = tuned_thresholds(c.scenario)
    ctrl = spec.ctrl
    optimizer = optax.adam(c.learning_rate)
    noise = ExplorationNoise(e.action_noise, e.waypoint_noise_lateral, e.waypoint_noise_speed)
    hub = partial(huber_loss, delta=c.huber_delta)
    option_capacity = max(c.replay_capacity // c.option_hold, c.num_envs) if arch.has_options \
        else c.num_envs  # the flat DDQN never uses it: the smallest buffer of the right shape
    sequences = arch.has_options and c.option_sequence > 1  # runs of options (Q(lambda))

    def rule(th=thresholds) -> RulePolicy:
        return RulePolicy(c.scenario, th, ctrl)

    def example_transition() -> Transition:
        obs = jnp.zeros((spec.obs_size,), jnp.float32)
        f, i = jnp.float32(0), jnp.int32(0)
        return Transition(obs=obs, option=i, throttle=i, steer=i, waypoint=i, r_b=f, r_t=f,
                          r_s=f, r_p=f, r=f, next_obs=obs, terminated=f)

    def example_option_transition() -> OptionTransition:
        obs = jnp.zeros((spec.obs_size,), jnp.float32)
        f = jnp.float32(0)
        return OptionTransition(obs=obs, option=jnp.int32(0), reward=f, discount=f,
                                next_obs=obs)

    def init_one(key) -> TrainState:
        k_net, k_env, k_run = jax.random.split(key, 3)
        nets = init_networks(k_net, spec)
        env_keys = jax.random.split(k_env, c.num_envs)
        obs, env_state = jax.vmap(env.reset, (0, None))(env_keys, params)
        rule_state = jax.vmap(lambda k: rule().init(k, None, None, None))(env_keys)
        b = c.num_envs
        slots = Slots(
            env_state=env_state, obs=obs, held=jnp.zeros((b,), jnp.int32),
            left=jnp.zeros((b,), jnp.int32), rule_state=rule_state,
            explore=jnp.ones((b,), bool), ep_return=jnp.zeros((b,), jnp.float32),
            ep_layers=jnp.zeros((b, 4), jnp.float32), ep_len=jnp.zeros((b,), jnp.int32),
            b_obs=obs, b_acc=jnp.zeros((b,), jnp.float32), b_disc=jnp.ones((b,), jnp.float32))
        return TrainState(
            nets=nets, target=nets,
            opt_state=optimizer.init(eqx.filter(nets, eqx.is_array)),
            replay=init_replay(example_transition(), c.replay_capacity),
            option_replay=init_replay(example_option_transition(), option_capacity),
            option_links=init_links(option_capacity, c.num_envs) if sequences else None,
            slots=slots, explore=ex.init_explore(e.period_episodes), key=k_run,
            step=jnp.int32(0), updates=jnp.int32(0))

    # ------------------------------------------------------------------ acting
    def act_one(key, nets, obs, env_state, held, left, rule_state, explore, epsilon, step):
        """Exploration-aware decision for one env: (Decision, held, left, new option?,
        rule_state)."""
        k_mix, k_th, k_low, k_eg1, k_eg2, k_eg3 = jax.random.split(key, 6)
        if not c.heuristic:  # the baselines explore epsilon-greedily
            eps = ex.linear_epsilon(step, e.greedy_eps_start, e.greedy_eps_end,
                                    e.greedy_decay_steps)
            d, held, left, new = arch.epsilon_decision(spec, nets, obs, held, left,
                                                       (k_eg1, k_eg2, k_eg3), eps)
            return d, held, left, new, rule_state
        fresh_g = greedy_option(spec, nets, obs, held)
        use_rule, noisy = ex.heuristic_mix(k_mix, explore, epsilon, e.reading)
        th = _select(ex.perturb_thresholds(k_th, thresholds, e.threshold_noise), thresholds,
                     noisy)
        fresh_r, rule_state = rule(th).decide(rule_state, env_state, params)
        option, left, new = hold_option(spec, held, left, jnp.where(use_rule, fresh_r, fresh_g))
        d_g = arch.greedy(spec, nets, obs, option)
        d_r = arch.rule_decision(spec, option, env_state, params, ctrl, k_low, noisy, noise)
        return _select(d_r, d_g, use_rule), option, left, new, rule_state

    def env_step(key, nets, slots: Slots, explore_state: ex.ExploreState, step):
        b = c.num_envs
        k_act, k_env = jax.random.split(key)
        act_keys = jax.random.split(k_act, b)
        env_keys = jax.random.split(k_env, b)
        d, held, left, new, rule_state = jax.vmap(
            act_one, (0, None, 0, 0, 0, 0, 0, 0, None, None))(
            act_keys, nets, slots.obs, slots.env_state, slots.held, slots.left,
            slots.rule_state, slots.explore, explore_state.epsilon, step)
        action = jax.vmap(lambda dd, s: arch.action(spec, dd, s, params, ctrl))(
            d, slots.env_state)
        obs, env_state, r, term, trunc, info = jax.vmap(auto_env.step, (0, 0, 0, None))(
            env_keys, slots.env_state, action, params)
        w = params.reward
        hr = hybrid_reward(info, d.option, w)
        r_p = trajectory_reward(info, d.option, w)
        layers = jnp.stack([hr["behavior"], hr["throttle"], hr["steering"], r_p], axis=-1)
        done = term | trunc
        termf = term.astype(jnp.float32)
        # N-step option return for the behavior layer (paper eq. 4: the option's N rewards
        # summed undiscounted, one gamma per decision).
        b_obs = jnp.where(new[:, None], slots.obs, slots.b_obs)
        b_acc = jnp.where(new, 0.0, slots.b_acc) + hr["behavior"]
        b_disc = jnp.full_like(slots.b_disc, c.gamma)
        option_ends = (left <= 0) | done
        k = c.reward_scale
        option = jnp.maximum(d.option, 0)
        transition = Transition(
            obs=slots.obs, option=option, throttle=d.throttle, steer=d.steer,
            waypoint=d.waypoint, r_b=k * hr["behavior"], r_t=k * hr["throttle"],
            r_s=k * hr["steering"], r_p=k * r_p, r=k * r, next_obs=info.final_obs,
            terminated=termf)
        option_transition = OptionTransition(obs=b_obs, option=option, reward=k * b_acc,
                                             discount=b_disc * (1.0 - termf),
                                             next_obs=info.final_obs)
        ep_return = slots.ep_return + r
        ep_layers = slots.ep_layers + layers
        ep_len = slots.ep_len + 1
        finished = {
            "episodes": done.sum(), "return": jnp.where(done, ep_return, 0.0).sum(),
            "length": jnp.where(done, ep_len, 0).sum(),
            **{o: (getattr(info, o) & done).sum() for o in OUTCOMES},
            **{LAYER_KEYS[i]: jnp.where(done, ep_layers[:, i], 0.0).sum() for i in range(4)},
        }
        explore_state = ex.record_episodes(explore_state, ep_return, done, e.eta, e.eps_min)
        new_explore = ex.in_exploration_period(explore_state.episodes, e.period_episodes)
        fresh_rule = jax.vmap(lambda kk: rule().init(kk, None, None, None))(env_keys)
        slots = Slots(
            env_state=env_state, obs=obs,
            # A new episode starts holding the conservative option, as the greedy policy
            # does (`LearnedPolicy.init`): the option margin compares with it.
            held=jnp.where(done, 0, held), left=jnp.where(done, 0, left),
            rule_state=_select(fresh_rule, rule_state, done),
            explore=jnp.where(done, new_explore, slots.explore),
            ep_return=jnp.where(done, 0.0, ep_return),
            ep_layers=jnp.where(done[:, None], 0.0, ep_layers),
            ep_len=jnp.where(done, 0, ep_len),
            b_obs=b_obs, b_acc=b_acc, b_disc=b_disc)
        return slots, explore_state, (transition, option_transition, option_ends, done), \
            finished

    # ------------------------------------------------------------------ learning
    def flat(x):
        """(R, L, ...) runs as (R * L, ...)."""
        return x.reshape((-1,) + x.shape[2:])

    def runs_of(fn, *xs):
        """`fn` of one transition applied to runs (R, L, ...): outputs (R, L, ...)."""
        out = jax.vmap(fn)(*(flat(x) for x in xs))
        return out.reshape(xs[0].shape[:2] + out.shape[1:])

    def behavior_td(nets, target, ob):
        """The behavior layer's Q-values, TD errors and their weights on an option batch:
        single options (paper eq. 4: one-step targets) or, with option_sequence > 1, runs
        of consecutive options (`sample_sequences`: (data, valid)) and their Q(lambda)
        targets, the invalid tail of a run weighted 0 (weights None: all count)."""
        if not sequences:
            q_b = jax.vmap(nets.behavior)(ob.obs)
            td_b = double_q_learning(q_b, ob.option, ob.reward, ob.discount,
                                     jax.vmap(target.behavior)(ob.next_obs),
                                     mask_options(spec, jax.vmap(nets.behavior)(ob.next_obs),
                                                  ob.option))
            return q_b, td_b, None
        ob, valid = ob
        q = runs_of(nets.behavior, ob.obs)
        s2 = ob.next_obs
        td = q_lambda_learning(q, ob.option, ob.reward, ob.discount,
                               runs_of(target.behavior, s2),
                               mask_options(spec, runs_of(nets.behavior, s2), ob.option),
                               valid, c.option_lambda)
        return flat(q), flat(td), flat(valid).astype(jnp.float32)

    def loss_fn(nets, target, batch: Transition, option_batch):
        """Sum of the layers' Huber TD losses, and each one by name. `option_batch`:
        OptionTransitions (B,), or runs of them (`behavior_td`); None without options."""
        disc = c.gamma * (1.0 - batch.terminated)
        s, s2 = batch.obs, batch.next_obs
        losses, stats = {}, {}
        b = b_next = None
        if arch.has_options:
            q_b, td_b, w_b = behavior_td(nets, target, option_batch)
            losses["loss_b"] = hub(td_b).mean() if w_b is None \
                else (w_b * hub(td_b)).sum() / w_b.sum()
            stats.update(layer_stats("loss_b", q_b, td_b))
            # The lower layers bootstrap under the option the behavior layer would pick at s'
            # (the held option instead measured worse: docs/experiments.md, The learner's
            # hypotheses, measured).
            b = batch.option
            q_next = mask_options(spec, jax.vmap(nets.behavior)(s2), b)
            b_next = jax.lax.stop_gradient(jnp.argmax(q_next, axis=-1))
        for layer in arch.layers:
            net, tgt = getattr(nets, layer.net), getattr(target, layer.net)
            now, nxt = ((s, b), (s2, b_next)) if layer.conditioned else ((s,), (s2,))
            q_now = jax.vmap(net)(*now)
            td = double_q_learning(q_now, layer.choice(spec, batch),
                                   getattr(batch, layer.reward), disc, jax.vmap(tgt)(*nxt),
                                   jax.vmap(net)(*nxt))
            losses[layer.loss] = hub(td).mean()
            stats.update(layer_stats(layer.loss, q_now, td))
        return sum(losses.values()), {**losses, **stats}

    def aux_zero():
        names = (["loss_b"] if arch.has_options else []) + [layer.loss for layer in arch.layers]
        return {k: jnp.float32(0.0) for n in names
                for k in (n, *layer_stats(n, jnp.zeros((1, 1)), jnp.zeros((1,))))}

    def update(key, state: TrainState):
        k_step, k_option = jax.random.split(key)
        batch = sample(state.replay, k_step, c.batch_size)
        if sequences:
            option_batch = sample_sequences(state.option_replay, state.option_links, k_option,
                                            c.batch_size // c.option_sequence, c.option_sequence)
        else:
            option_batch = sample(state.option_replay, k_option, c.batch_size) \
                if arch.has_options else None
        grads, aux = eqx.filter_grad(loss_fn, has_aux=True)(state.nets, state.target, batch,
                                                            option_batch)
        upd, opt_state = optimizer.update(grads, state.opt_state,
                                          eqx.filter(state.nets, eqx.is_array))
        nets = eqx.apply_updates(state.nets, upd)
        updates = state.updates + 1
        target = _select(nets, state.target, updates % c.target_period == 0)  # hard copies
        return dataclasses.replace(state, nets=nets, target=target, opt_state=opt_state,
                                   updates=updates), aux

    def iteration(state: TrainState, _):
        key, k_env, k_upd = jax.random.split(state.key, 3)
        slots, explore_state, (transition, option_transition, option_ends, done), finished = \
            env_step(k_env, state.nets, state.slots, state.explore, state.step)
        option_replay, option_links = state.option_replay, state.option_links
        if sequences:
            option_replay, option_links = add_linked(option_replay, option_links,
                                                     option_transition, option_ends, done)
        elif arch.has_options:
            option_replay = add_where(option_replay, option_transition, option_ends)
        state = dataclasses.replace(
            state, slots=slots, explore=explore_state, key=key,
            replay=add_batch(state.replay, transition), option_replay=option_replay,
            option_links=option_links, step=state.step + 1)

        def learn(st):
            def body(carry, k):
                st, _ = carry
                st, aux = update(k, st)
                return (st, aux), None

            (st, aux), _ = jax.lax.scan(body, (st, aux_zero()),
                                        jax.random.split(k_upd, c.updates_per_step))
            return st, aux

        if c.updates_per_step > 0:
            state, aux = jax.lax.cond(state.step > c.warmup_steps, learn,
                                      lambda st: (st, aux_zero()), state)
        else:
            aux = aux_zero()
        return state, {**finished, **aux}

    def chunk_one(state: TrainState):
        """`chunk_steps` iterations; metrics summed over the chunk (losses averaged)."""
        state, m = jax.lax.scan(iteration, state, None, length=c.chunk_steps)
        out = {k: reduce_chunk(k, v) for k, v in m.items()}
        out["epsilon"] = state.explore.epsilon if c.heuristic else ex.linear_epsilon(
            state.step, e.greedy_eps_start, e.greedy_eps_end, e.greedy_decay_steps)
        out["total_episodes"] = state.explore.episodes
        return state, out

    def train(keys):
        state = jax.vmap(init_one)(keys)
        return jax.lax.scan(lambda st, _: jax.vmap(chunk_one)(st), state, None,
                            length=c.num_chunks)

    eval_params = eval_params_of(c, params)
    max_steps = int(eval_params.max_steps)

    def validate(nets, keys) -> EpisodeRecord:
        program_policy = lambda n: LearnedPolicy(  # noqa: E731
            nets=n, spec=spec, name=c.agent, observation=c.observation)
        return eqx.filter_vmap(
            lambda n: episode_batch(env, program_policy(n), eval_params, keys, max_steps))(nets)

    return TrainProgram(config=c, env=env, env_params=params, eval_params=eval_params,
                        spec=spec, thresholds=thresholds, ctrl=ctrl,
                        init=jax.jit(jax.vmap(init_one)), chunk=jax.jit(jax.vmap(chunk_one)),
                        train=jax.jit(train), update=jax.jit(jax.vmap(update)),
                        validate=eqx.filter_jit(validate))


def layer_stats(loss_name: str, q, td) -> dict:
    """A layer's learning diagnostics on one batch, named after its loss (`loss_t` ->
    `qabs_t`, ...): the mean and the largest |Q| over the batch's Q-values `q` (batch, A) and
    the mean |TD error| of `td` (batch,)."""
    layer = loss_name[len("loss_"):]
    a = jax.lax.stop_gradient(jnp.abs(q))
    return {f"qabs_{layer}": a.mean(), f"qmax_{layer}": a.max(),
            f"td_{layer}": jax.lax.stop_gradient(jnp.abs(td)).mean()}


def reduce_chunk(name: str, values):
    """A chunk's metric from its per-iteration values: the largest |Q| is the chunk's
    maximum, every other learning statistic (losses, mean |Q|, mean |TD|) its mean, and the
    counts (episodes, outcomes, rewards) their sum."""
    if name.startswith("qmax_"):
        return values.max()
    if name.startswith(LEARNING_STATS):
        return values.mean()
    return values.sum()


def seed_keys(seed: int, num_seeds: int):
    """Per-seed keys (S, 2) derived from one integer seed."""
    return jax.random.split(jax.random.PRNGKey(seed), num_seeds)


def validation_keys(config: TrainConfig):
    """The held-out validation cases of a run: `eval_cases` keys of `eval_seed`."""
    return case_keys(config.eval_seed, config.eval_cases)
