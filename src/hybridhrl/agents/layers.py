"""One layer of a trained HybridHRL agent paired with the rule's other layer: which layer
holds the agent back.

    pair_with_rule(policy, "behavior")  # its options, the options' own controllers drive
    pair_with_rule(policy, "action")    # the rule's options, its action layers drive

`keep="behavior"`: the agent's behavior layer chooses (and holds, `AgentSpec.option_hold`)
the option, the option's built-in controller drives (`control.options.option_action`: what
the rule, the look-ahead planner and the peer learners drive). `keep="action"`: the rule
chooses the option, the agent's action layers (2-layer throttle and steering, 3-layer
waypoints) drive it. Either, against the whole agent and the rule on the same cases, says
which layer's decisions cost safety (docs/experiments.md, Q(lambda) targets for the HybridHRL
layers).
"""

from __future__ import annotations

import equinox as eqx

from hybridhrl.agents.base import make_output
from hybridhrl.agents.learned import LearnedPolicy, architecture
from hybridhrl.agents.names import PAIRED_LAYERS
from hybridhrl.agents.rule import RulePolicy, tuned_thresholds
from hybridhrl.agents.spec import greedy_option, hold_option
from hybridhrl.control.options import option_action

KEEP = PAIRED_LAYERS


def check_pairable(policy, keep: str) -> None:
    """ValueError naming the problem unless `policy` has layers to pair (a HybridHRL
    checkpoint: a behavior layer over action layers) and `keep` is one of KEEP."""
    if keep not in KEEP:
        raise ValueError(f"layers = {keep!r} must be one of {list(KEEP)}")
    if not isinstance(policy, LearnedPolicy) or not architecture(policy.spec).has_options:
        name = getattr(policy, "name", type(policy).__name__)
        raise ValueError(f"layers = {keep!r}: policy {name!r} has no behavior layer over "
                         "action layers to pair with the rule's (a hybrid2 or hybrid3 "
                         "checkpoint has)")


class LayerPair(eqx.Module):
    """The trained agent `learned`'s layer `keep` ('behavior' or 'action') with the rule's
    other one, behind the common `Policy` interface; state (held option, steps left, the
    rule's state)."""

    learned: LearnedPolicy
    rule: RulePolicy
    keep: str = eqx.field(static=True)

    @property
    def name(self) -> str:
        return f"{self.learned.name} ({self.keep} layer + rule)"

    @property
    def observation(self) -> str:
        return self.learned.observation

    def init(self, key, obs, env_state, env_params):
        held = self.learned.init(key, obs, env_state, env_params)
        return (*held, self.rule.init(key, obs, env_state, env_params))

    def act(self, key, policy_state, obs, env_state, env_params):
        held, left, rule_state = policy_state
        learned, spec, ctrl = self.learned, self.learned.spec, self.learned.controllers
        if self.keep == "behavior":
            option, left, _ = hold_option(spec, held, left,
                                          greedy_option(spec, learned.nets, obs, held))
            action = option_action(spec.scenario, option, env_state, env_params, ctrl)
            return make_output(action, option), (option, left, rule_state)
        out, rule_state = self.rule.act(key, rule_state, obs, env_state, env_params)
        arch = architecture(spec)
        d = arch.greedy(spec, learned.nets, obs, out.option)
        action = arch.action(spec, d, env_state, env_params, ctrl)
        return make_output(action, out.option, arch.output_waypoint(d)), \
            (held, left, rule_state)


def pair_with_rule(policy: LearnedPolicy, keep: str) -> LayerPair:
    """`policy`'s layer `keep` paired with the rule (its tuned thresholds, driving with the
    agent's controllers); ValueError as `check_pairable`."""
    check_pairable(policy, keep)
    scenario = policy.spec.scenario
    return LayerPair(learned=policy, rule=RulePolicy(scenario, tuned_thresholds(scenario),
                                                     policy.controllers), keep=keep)
