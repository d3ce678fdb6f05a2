"""The compiled training loop: `make_train(config) -> Trainer`; `trainer.train(key)` is pure.

One iteration steps the B environments of a seed once (AutoReset), stores the B transitions,
records the finished episodes for the exploration schedule and runs `updates_per_step`
Double DQN updates. Two buffers: the step replay (one entry per env step) trains the lower
layers; the option replay (one entry per finished option: start state, option, summed
reward, end state) trains the behavior layer, so its batches are all option transitions
(sampling the step replay and masking the unfinished options left about 1 in `option_hold`
rows of a batch; left turn, quick preset, 3 seeds: 82.1 +- 3.0 % success against
77.8 +- 0.8 %). A chunk is `chunk_steps` iterations in one `lax.scan`; seeds are
`vmap`ped over the whole chunk. The Python driver (`run_training`) loops over chunks for
progress, logs, evaluation and checkpoints.

Targets (per network, each with its own reward, paper eq. 3-4):
  behavior    Y^b = sum of the option's N step rewards r^b + gamma (1 - term)
                    Q^b'(s', argmax Q^b(s'))   (eq. 4: undiscounted inside the option, one
                    gamma per behavior decision; s' is the state where the option ended)
  throttle    Y^t = r^t + gamma (1 - term) Q^t'(s', b', argmax Q^t(s', b')), with b' the
                    online greedy option at s' (likewise steering; three-layer trajectory
                    with r^p)
  flat DDQN   Y   = r + gamma (1 - term) Q'(s', argmax Q(s'))
Truncation (reaching max_steps) is not termination: its target bootstraps.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import optax

from hybridhrl.agents import rule as rule_mod
from hybridhrl.agents.base import NO_OPTION
from hybridhrl.agents.hybrid import (
    AgentSpec,
    Decision,
    HybridPolicy,
    decision_action,
    greedy_low,
    greedy_option,
    hold_option,
    init_networks,
)
from hybridhrl.agents.networks import bin_values, nearest_bin
from hybridhrl.agents.options import NUM_OPTIONS
from hybridhrl.agents.pid import ControllerParams
from hybridhrl.agents.waypoints import (
    WaypointGrid,
    nearest_waypoint,
    rule_waypoint,
    waypoint_targets,
)
from hybridhrl.env import AutoReset, IntersectionEnv, default_params
from hybridhrl.train import exploration as ex
from hybridhrl.train.config import TrainConfig
from hybridhrl.train.hybrid_reward import hybrid_reward, trajectory_reward
from hybridhrl.train.losses import double_q_learning, huber_loss, large_margin_loss
from hybridhrl.train.replay import Replay, add_batch, add_where, init_replay, sample

OUTCOMES = ("success", "collision", "off_road", "timeout")
LAYER_KEYS = ("r_behavior", "r_throttle", "r_steering", "r_trajectory")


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
    replay: Replay  # one entry per env step (lower layers, flat DDQN)
    option_replay: Replay  # one entry per finished option (behavior layer, eq. 4)
    slots: Slots
    explore: ex.ExploreState
    key: jnp.ndarray
    step: jnp.ndarray  # int32 iterations done
    updates: jnp.ndarray  # int32 gradient updates done
    avg_nets: eqx.Module | None = None  # moving average of `nets` (policy_ema > 0), else None

    @property
    def policy_nets(self) -> eqx.Module:
        """The networks evaluated and shipped: the moving average when kept, else `nets`."""
        return self.nets if self.avg_nets is None else self.avg_nets


def agent_spec(config: TrainConfig, obs_size: int) -> AgentSpec:
    n = config.network
    grid = WaypointGrid(lateral_offsets=n.lateral_offsets, speed_levels=n.speed_levels,
                        lookahead=n.lookahead)
    return AgentSpec(architecture=config.architecture, scenario=config.scenario,
                     obs_size=obs_size, hidden=n.hidden, throttle_bins=n.throttle_bins,
                     steer_bins=n.steer_bins, grid=grid, option_hold=config.option_hold,
                     stopping_rule=config.stopping_rule, commit_rule=config.commit_rule)


def rule_thresholds(scenario: str):
    """The rule's tuned thresholds (hybridhrl/configs/rule_<scenario>.json, else the code
    defaults)."""
    from hybridhrl.evaluate.tune import load_preset  # noqa: PLC0415

    return load_preset(scenario)


def _select(tree_a, tree_b, pred):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), tree_a, tree_b)


def _polyak(online, target, tau):
    """target + tau * (online - target) on the array leaves."""
    new, static = eqx.partition(online, eqx.is_array)
    old, _ = eqx.partition(target, eqx.is_array)
    return eqx.combine(optax.incremental_update(new, old, tau), static)


@dataclasses.dataclass(frozen=True, eq=False)
class Trainer:
    """Everything static about one training run, and its pure functions."""

    config: TrainConfig

    def __post_init__(self):
        c = self.config
        env = IntersectionEnv(c.scenario, observation=c.observation)
        object.__setattr__(self, "env", env)
        object.__setattr__(self, "auto_env", AutoReset(env))
        object.__setattr__(self, "env_params", default_params(c.scenario, **c.env_overrides))
        object.__setattr__(self, "spec", agent_spec(c, env.observation_size))
        object.__setattr__(self, "thresholds", rule_thresholds(c.scenario))
        object.__setattr__(self, "ctrl", ControllerParams())
        total_updates = max(1, (c.total_steps - c.warmup_steps) * c.updates_per_step)
        lr = c.learning_rate if c.lr_end_factor == 1.0 else optax.linear_schedule(
            c.learning_rate, c.learning_rate * c.lr_end_factor, total_updates)
        adam = optax.adam(lr)
        object.__setattr__(self, "optimizer", adam if c.grad_clip <= 0 else optax.chain(
            optax.clip_by_global_norm(c.grad_clip), adam))
        object.__setattr__(self, "chunk", jax.jit(jax.vmap(self._chunk)))
        object.__setattr__(self, "init", jax.jit(jax.vmap(self._init)))

    # ------------------------------------------------------------------ state
    def policy(self, nets) -> HybridPolicy:
        return HybridPolicy(nets=nets, spec=self.spec, ctrl=self.ctrl, name=self.config.agent,
                            observation=self.config.observation)

    def _rule(self, thresholds=None):
        return rule_mod.RulePolicy(self.config.scenario,
                                   self.thresholds if thresholds is None else thresholds,
                                   self.ctrl)

    def _example_transition(self):
        d = self.spec.obs_size
        f, i = jnp.float32(0), jnp.int32(0)
        obs = jnp.zeros((d,), jnp.float32)
        return {"obs": obs, "option": i, "throttle": i, "steer": i, "waypoint": i,
                "r_b": f, "r_t": f, "r_s": f, "r_p": f, "r": f, "next_obs": obs,
                "terminated": f, "demo": f}

    def _example_option_transition(self):
        obs = jnp.zeros((self.spec.obs_size,), jnp.float32)
        f = jnp.float32(0)
        return {"b_obs": obs, "option": jnp.int32(0), "r_bn": f, "disc_bn": f, "next_obs": obs,
                "demo": f}

    @property
    def option_capacity(self) -> int:
        """Entries of the option-level replay: the step buffer's span in option decisions
        (the flat DDQN never uses it: the smallest buffer that keeps the state's shape)."""
        c = self.config
        if self.spec.architecture == "ddqn":
            return c.num_envs
        return max(c.replay_capacity // c.option_hold, c.num_envs)

    def _init(self, key) -> TrainState:
        c = self.config
        k_net, k_env, k_run = jax.random.split(key, 3)
        nets = init_networks(k_net, self.spec)
        env_keys = jax.random.split(k_env, c.num_envs)
        obs, env_state = jax.vmap(self.env.reset, (0, None))(env_keys, self.env_params)
        rule_state = jax.vmap(lambda k: self._rule().init(k, None, None, None))(env_keys)
        b = c.num_envs
        slots = Slots(
            env_state=env_state, obs=obs, held=jnp.zeros((b,), jnp.int32),
            left=jnp.zeros((b,), jnp.int32), rule_state=rule_state,
            explore=jnp.ones((b,), bool), ep_return=jnp.zeros((b,), jnp.float32),
            ep_layers=jnp.zeros((b, 4), jnp.float32), ep_len=jnp.zeros((b,), jnp.int32),
            b_obs=obs, b_acc=jnp.zeros((b,), jnp.float32), b_disc=jnp.ones((b,), jnp.float32))
        return TrainState(
            nets=nets, target=nets,
            opt_state=self.optimizer.init(eqx.filter(nets, eqx.is_array)),
            replay=init_replay(self._example_transition(), c.replay_capacity),
            option_replay=init_replay(self._example_option_transition(),
                                      self.option_capacity),
            slots=slots, explore=ex.init_explore(c.exploration.period_episodes), key=k_run,
            step=jnp.int32(0), updates=jnp.int32(0),
            avg_nets=nets if c.policy_ema > 0 else None)

    # ------------------------------------------------------------------ acting
    def _rule_decision(self, key, noise, option, rule_state, env_state):
        """The rule's lower-layer choice under `option`, noised where `noise`."""
        c, spec, p = self.config, self.spec, self.env_params
        if spec.architecture == "hybrid3":
            wp = rule_waypoint(c.scenario, option, env_state, p, spec.grid)
            e = c.exploration
            scale = jnp.array([e.waypoint_noise_lateral, e.waypoint_noise_lateral,
                               e.waypoint_noise_speed])
            wp = wp + jnp.where(noise, 1.0, 0.0) * scale * jax.random.normal(key, (3,))
            cands = waypoint_targets(c.scenario, option, env_state, p, spec.grid)
            zero = jnp.int32(0)
            return Decision(option=option, throttle=zero, steer=zero,
                            waypoint=nearest_waypoint(cands, wp))
        a = rule_mod.option_action(c.scenario, option, env_state, p, self.ctrl)
        a = a + jnp.where(noise, c.exploration.action_noise, 0.0) * jax.random.normal(key, (2,))
        a = jnp.clip(a, -1.0, 1.0)
        return Decision(option=option,
                        throttle=nearest_bin(bin_values(spec.throttle_bins), a[0]),
                        steer=nearest_bin(bin_values(spec.steer_bins), a[1]),
                        waypoint=jnp.int32(0))

    def _act_one(self, key, nets, slot_obs, env_state, held, left, rule_state, explore,
                 epsilon, step):
        """Exploration-aware decision for one env. Returns (Decision, held, left, new_option,
        rule_state, demo): demo is True when the rule chose (the transition is a
        demonstration for the large-margin loss)."""
        c, spec = self.config, self.spec
        e = c.exploration
        k_mix, k_th, k_low, k_eg1, k_eg2, k_eg3 = jax.random.split(key, 6)
        if spec.architecture == "ddqn":
            d = greedy_low(spec, nets, slot_obs, 0)
            eps = ex.linear_epsilon(step, e.greedy_eps_start, e.greedy_eps_end,
                                    e.greedy_decay_steps)
            j = ex.epsilon_greedy(k_eg1, d.throttle * spec.steer_bins + d.steer,
                                  spec.num_joint, eps)
            d = Decision(option=jnp.int32(NO_OPTION), throttle=j // spec.steer_bins,
                         steer=j % spec.steer_bins, waypoint=jnp.int32(0))
            return d, held, left, jnp.bool_(True), rule_state, jnp.bool_(False)
        fresh_g = greedy_option(nets, slot_obs)
        if not c.heuristic:
            eps = ex.linear_epsilon(step, e.greedy_eps_start, e.greedy_eps_end,
                                    e.greedy_decay_steps)
            fresh = ex.epsilon_greedy(k_eg1, fresh_g, NUM_OPTIONS, eps)
            option, left, new = hold_option(spec, held, left, fresh)
            d = greedy_low(spec, nets, slot_obs, option)
            if spec.architecture == "hybrid2":
                d = Decision(option=option,
                             throttle=ex.epsilon_greedy(k_eg2, d.throttle, spec.throttle_bins, eps),
                             steer=ex.epsilon_greedy(k_eg3, d.steer, spec.steer_bins, eps),
                             waypoint=d.waypoint)
            else:
                d = Decision(option=option, throttle=d.throttle, steer=d.steer,
                             waypoint=ex.epsilon_greedy(k_eg2, d.waypoint, spec.num_waypoints,
                                                        eps))
            return d, option, left, new, rule_state, jnp.bool_(False)
        use_rule, noise = ex.heuristic_mix(k_mix, explore, epsilon, e.reading)
        th = _select(ex.perturb_thresholds(k_th, self.thresholds, e.threshold_noise),
                     self.thresholds, noise)
        fresh_r, rule_state = self._rule(th).decide(rule_state, env_state, self.env_params)
        fresh = jnp.where(use_rule, fresh_r, fresh_g)
        option, left, new = hold_option(spec, held, left, fresh)
        d_g = greedy_low(spec, nets, slot_obs, option)
        d_r = self._rule_decision(k_low, noise, option, rule_state, env_state)
        return _select(d_r, d_g, use_rule), option, left, new, rule_state, use_rule

    # ------------------------------------------------------------------ one iteration
    def _env_step(self, key, nets, slots: Slots, explore_state: ex.ExploreState, step):
        c, spec = self.config, self.spec
        b = c.num_envs
        k_act, k_env = jax.random.split(key)
        act_keys = jax.random.split(k_act, b)
        env_keys = jax.random.split(k_env, b)
        d, held, left, new, rule_state, demo = jax.vmap(
            self._act_one, (0, None, 0, 0, 0, 0, 0, 0, None, None))(
            act_keys, nets, slots.obs, slots.env_state, slots.held, slots.left,
            slots.rule_state, slots.explore, explore_state.epsilon, step)
        action = jax.vmap(decision_action, (None, 0, 0, None, None))(
            spec, d, slots.env_state, self.env_params, self.ctrl)
        obs, env_state, r, term, trunc, info = jax.vmap(
            self.auto_env.step, (0, 0, 0, None))(env_keys, slots.env_state, action,
                                                 self.env_params)
        w = self.env_params.reward
        hr = hybrid_reward(info, d.option, w)
        r_p = trajectory_reward(info, d.option, w)
        layers = jnp.stack([hr["behavior"], hr["throttle"], hr["steering"], r_p], axis=-1)
        done = term | trunc
        termf = term.astype(jnp.float32)
        # N-step option return for the behavior layer.
        b_obs = jnp.where(new[:, None], slots.obs, slots.b_obs)
        b_acc = jnp.where(new, 0.0, slots.b_acc)
        b_disc = jnp.where(new, 1.0, slots.b_disc)
        # Paper eq. 4: the option's N rewards summed undiscounted, one gamma per decision.
        b_acc = b_acc + hr["behavior"]
        b_disc = jnp.full_like(b_disc, c.gamma)
        option_ends = (left <= 0) | done
        k = c.reward_scale
        transition = {
            "obs": slots.obs, "option": jnp.maximum(d.option, 0), "throttle": d.throttle,
            "steer": d.steer, "waypoint": d.waypoint, "r_b": k * hr["behavior"],
            "r_t": k * hr["throttle"], "r_s": k * hr["steering"], "r_p": k * r_p, "r": k * r,
            "next_obs": info["final_obs"], "terminated": termf, "demo": demo.astype(jnp.float32),
        }
        option_transition = {
            "b_obs": b_obs, "option": jnp.maximum(d.option, 0), "r_bn": k * b_acc,
            "disc_bn": b_disc * (1.0 - termf), "next_obs": info["final_obs"],
            "demo": demo.astype(jnp.float32),
        }
        ep_return = slots.ep_return + r
        ep_layers = slots.ep_layers + layers
        ep_len = slots.ep_len + 1
        outcomes = {k: (info[k] & done) for k in OUTCOMES}
        finished = {
            "episodes": done.sum(), "return": jnp.where(done, ep_return, 0.0).sum(),
            "length": jnp.where(done, ep_len, 0).sum(),
            **{k: v.sum() for k, v in outcomes.items()},
            **{LAYER_KEYS[i]: jnp.where(done, ep_layers[:, i], 0.0).sum() for i in range(4)},
        }
        explore_state = ex.record_episodes(explore_state, ep_return, done,
                                           c.exploration.eta, c.exploration.eps_min)
        new_explore = ex.in_exploration_period(explore_state.episodes,
                                               c.exploration.period_episodes)
        fresh_rule = jax.vmap(lambda k: self._rule().init(k, None, None, None))(env_keys)
        slots = Slots(
            env_state=env_state, obs=obs,
            held=held, left=jnp.where(done, 0, left),
            rule_state=_select(fresh_rule, rule_state, done),
            explore=jnp.where(done, new_explore, slots.explore),
            ep_return=jnp.where(done, 0.0, ep_return),
            ep_layers=jnp.where(done[:, None], 0.0, ep_layers),
            ep_len=jnp.where(done, 0, ep_len),
            b_obs=b_obs, b_acc=b_acc, b_disc=b_disc)
        return slots, explore_state, (transition, option_transition, option_ends), finished

    # ------------------------------------------------------------------ learning
    def _loss(self, nets, target, batch, option_batch):
        c, spec = self.config, self.spec
        gamma = c.gamma
        disc = gamma * (1.0 - batch["terminated"])
        s, s2 = batch["obs"], batch["next_obs"]
        hub = partial(huber_loss, delta=c.huber_delta)
        if spec.architecture == "ddqn":
            j = batch["throttle"] * spec.steer_bins + batch["steer"]
            td = double_q_learning(jax.vmap(nets.q)(s), j, batch["r"], disc,
                                   jax.vmap(target.q)(s2), jax.vmap(nets.q)(s2))
            loss = hub(td).mean()
            return loss, {"loss_q": loss}
        # Behavior layer: N-step option return (eq. 4), sampled from finished options.
        ob = option_batch
        q_b = jax.vmap(nets.behavior)(ob["b_obs"])
        td_b = double_q_learning(q_b, ob["option"], ob["r_bn"], ob["disc_bn"],
                                 jax.vmap(target.behavior)(ob["next_obs"]),
                                 jax.vmap(nets.behavior)(ob["next_obs"]))
        loss_b = hub(td_b).mean()
        lam, demo = c.demo_margin_weight, batch["demo"]
        if lam > 0:  # DQfD large margin on the rule's options
            m_b = large_margin_loss(q_b, ob["option"], c.demo_margin)
            loss_b = loss_b + lam * (ob["demo"] * m_b).mean()
        # The lower layers bootstrap under the option the behavior layer would pick next.
        b_next = jax.lax.stop_gradient(jnp.argmax(jax.vmap(nets.behavior)(s2), axis=-1))
        b = batch["option"]

        def layer(name, a, r):
            net, tgt = getattr(nets, name), getattr(target, name)
            q_tm1 = jax.vmap(net)(s, b)
            td = double_q_learning(q_tm1, a, r, disc, jax.vmap(tgt)(s2, b_next),
                                   jax.vmap(net)(s2, b_next))
            loss = hub(td).mean()
            if lam > 0:  # DQfD large margin on the rule's actions
                loss = loss + lam * (demo * large_margin_loss(q_tm1, a, c.demo_margin)).mean()
            return loss

        if spec.architecture == "hybrid2":
            loss_t = layer("throttle", batch["throttle"], batch["r_t"])
            loss_s = layer("steer", batch["steer"], batch["r_s"])
            aux = {"loss_b": loss_b, "loss_t": loss_t, "loss_s": loss_s}
            return loss_b + loss_t + loss_s, aux
        loss_p = layer("trajectory", batch["waypoint"], batch["r_p"])
        return loss_b + loss_p, {"loss_b": loss_b, "loss_p": loss_p}

    def _update(self, key, state: TrainState):
        c = self.config
        k_step, k_option = jax.random.split(key)
        batch = sample(state.replay, k_step, c.batch_size)
        option_batch = None if self.spec.architecture == "ddqn" else sample(
            state.option_replay, k_option, c.batch_size)  # the flat DDQN has no options
        grads, aux = eqx.filter_grad(self._loss, has_aux=True)(state.nets, state.target, batch,
                                                               option_batch)
        upd, opt_state = self.optimizer.update(grads, state.opt_state,
                                               eqx.filter(state.nets, eqx.is_array))
        nets = eqx.apply_updates(state.nets, upd)
        updates = state.updates + 1
        if c.target_tau > 0:  # Polyak averaging every update
            target = _polyak(nets, state.target, c.target_tau)
        else:  # hard copy every target_period updates
            target = _select(nets, state.target, updates % c.target_period == 0)
        avg = None if state.avg_nets is None else _polyak(nets, state.avg_nets, c.policy_ema)
        return dataclasses.replace(state, nets=nets, target=target, opt_state=opt_state,
                                   updates=updates, avg_nets=avg), aux

    def _aux_zero(self):
        a = self.spec.architecture
        names = {"ddqn": ["loss_q"], "hybrid2": ["loss_b", "loss_t", "loss_s"],
                 "hybrid3": ["loss_b", "loss_p"]}[a]
        return {n: jnp.float32(0.0) for n in names}

    def _iteration(self, state: TrainState, _):
        c = self.config
        key, k_env, k_upd = jax.random.split(state.key, 3)
        slots, explore_state, (transition, option_transition, option_ends), finished = \
            self._env_step(k_env, state.nets, state.slots, state.explore, state.step)
        state = dataclasses.replace(
            state, slots=slots, explore=explore_state, key=key,
            replay=add_batch(state.replay, transition),
            option_replay=state.option_replay if self.spec.architecture == "ddqn" else add_where(
                state.option_replay, option_transition, option_ends),
            step=state.step + 1)

        def learn(st):
            def body(carry, k):
                st, _ = carry
                st, aux = self._update(k, st)
                return (st, aux), None

            (st, aux), _ = jax.lax.scan(body, (st, self._aux_zero()),
                                        jax.random.split(k_upd, c.updates_per_step))
            return st, aux

        if c.updates_per_step > 0:
            state, aux = jax.lax.cond(state.step > c.warmup_steps, learn,
                                      lambda st: (st, self._aux_zero()), state)
        else:
            aux = self._aux_zero()
        return state, {**finished, **aux}

    def _chunk(self, state: TrainState):
        """`chunk_steps` iterations; metrics summed over the chunk (losses averaged)."""
        state, m = jax.lax.scan(self._iteration, state, None, length=self.config.chunk_steps)
        out = {k: (v.mean() if k.startswith("loss") else v.sum()) for k, v in m.items()}
        e = self.config.exploration
        out["epsilon"] = state.explore.epsilon if self.config.heuristic else ex.linear_epsilon(
            state.step, e.greedy_eps_start, e.greedy_eps_end, e.greedy_decay_steps)
        out["total_episodes"] = state.explore.episodes
        return state, out

    # ------------------------------------------------------------------ pure whole run
    def train(self, keys):
        """The whole run as one pure function of the seed keys (S, 2).

        Returns (final state, metrics with leaves of shape (num_chunks, S)).
        """
        if "_train_jit" not in self.__dict__:
            def run(keys):
                state = jax.vmap(self._init)(keys)
                return jax.lax.scan(lambda st, _: jax.vmap(self._chunk)(st), state, None,
                                    length=self.config.num_chunks)

            object.__setattr__(self, "_train_jit", jax.jit(run))
        return self._train_jit(keys)


_TRAINERS: dict = {}


def make_train(config: TrainConfig) -> Trainer:
    """The training program of `config` (cached per config, so compiled code is shared);
    `make_train(c).train(keys)` runs it all."""
    if config not in _TRAINERS:
        _TRAINERS[config] = Trainer(config)
    return _TRAINERS[config]


def seed_keys(seed: int, num_seeds: int):
    """Per-seed keys (S, 2) derived from one integer seed."""
    return jax.random.split(jax.random.PRNGKey(seed), num_seeds)
