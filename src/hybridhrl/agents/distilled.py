"""The distilled planner: the look-ahead's left-turn decision learned into the agent's view.

    policy = DistilledPolicy(actor=actor, tau=jnp.float32(0.3))   # train.distill trains both

A behavior layer that reads only the observation (the env's `conflict_time` vector by
default: the paper's 24 features and each target's conflict gap and time) and decides WAIT or
GO every 0.5 s: GO while the predicted risk of driving the GO plan from here,
sigmoid(actor(obs)), is at most `tau`, else WAIT. It re-decides at every decision (a GO may
be given up while the turn can still stop), which measured 14 points of safe success above
the same labels under a commit (docs/experiments.md, "Distilling the look-ahead's GO into the
agent's observation"). Below the decision it is the look-ahead planner's lower level
(`agents.lookahead`): the options' controllers held inside nuPlan's comfort bounds and, while
waiting, the hard stop at WAIT's stopping point when a comfortable one no longer fits; those
read the ego's own state and the road, never another car.

The network is a `agents.ppo.PPOActor` with one output (a logit). `train.distill` fits it to
the look-ahead's risk (the share of its 16 sampled futures in which the GO plan fails) at the
states the policy itself visits (DAgger), and picks `tau` on the tuning cases.
Left turn only: go straight's look-ahead decides from `lane_blocked` on the privileged state.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.lookahead import LookaheadPlanner
from hybridhrl.agents.ppo import PPOActor, actor_like, network_of
from hybridhrl.env.observation import observation_size

SCENARIOS = ("left_turn",)  # the scenarios a distilled planner exists for
AGENT = "distill"  # the `agent` of a distilled run's config (checkpoint header)


class DistilledPolicy(eqx.Module):
    """WAIT / GO from the predicted risk of GO, re-decided every `decision_every` steps; the
    look-ahead's lower level drives (a planning policy: `agents.base.policy_step`)."""

    actor: PPOActor  # obs (observation_size,) -> (1,) logit of the risk of GO from here
    tau: jnp.ndarray  # float32 [-], GO while sigmoid(logit) <= tau
    inner: LookaheadPlanner = dataclasses.field(
        default_factory=lambda: LookaheadPlanner("left_turn"))
    name: str = eqx.field(static=True, default=AGENT)
    observation: str = eqx.field(static=True, default="conflict_time")

    @property
    def decision_every(self) -> int:
        return self.inner.decision_every

    def risk(self, obs):
        """Predicted share of failing GO futures from the state seen as `obs`, in [0, 1]."""
        return jax.nn.sigmoid(self.actor(obs)[0])

    def init(self, key, obs, env_state, env_params):
        return self.inner.init(key, obs, env_state, env_params)

    def plan(self, key, policy_state, obs, env_state, env_params):
        del key, env_state, env_params
        go = self.risk(obs) <= self.tau
        return dataclasses.replace(policy_state, committed=go, changing=go)

    def act(self, key, policy_state, obs, env_state, env_params):
        return self.inner.act(key, policy_state, obs, env_state, env_params)


class DistilledNets(eqx.Module):
    """What a distilled run's policy checkpoint holds: every seed's network and threshold."""

    actor: PPOActor  # leaves (S, ...)
    tau: jnp.ndarray  # (S,) float32


def check_scenario(scenario: str, owner: str = "DistillConfig") -> str:
    if scenario not in SCENARIOS:
        raise ValueError(f"{owner}.scenario = {scenario!r}: the distilled planner exists for "
                         "the left turn only (go straight's look-ahead decides from the "
                         "privileged lane_blocked test)")
    return scenario


def policy_like(config: dict) -> DistilledNets:
    """The stacked networks (leaves (S, ...)) a distilled run's policy checkpoint of `config`
    holds (shapes only: reading a checkpoint compiles nothing)."""
    hidden, activation, norm = network_of(config)
    seeds = int(config["num_seeds"])
    check_scenario(config["scenario"])

    def stacked():
        one = actor_like(observation_size(config["observation"]), hidden, activation,
                         num_actions=1, layer_norm=norm)
        actor = jax.tree_util.tree_map(lambda x: jnp.zeros((seeds, *x.shape), x.dtype), one)
        return DistilledNets(actor=actor, tau=jnp.zeros((seeds,), jnp.float32))

    return eqx.filter_eval_shape(stacked)


def policy_of(config: dict, nets: DistilledNets) -> DistilledPolicy:
    """The policy of one seed's networks (`checkpoint.seed_slice(nets, s, s + 1)`)."""
    return DistilledPolicy(actor=nets.actor, tau=nets.tau, name=config["agent"],
                           observation=config["observation"])
