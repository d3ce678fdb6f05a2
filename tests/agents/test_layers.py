"""A trained agent's layer paired with the rule's other one (`agents.layers`): the kept
layer decides exactly as in the whole agent, the rule's layer exactly as the rule."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

from hybridhrl.agents.layers import LayerPair, check_pairable, pair_with_rule
from hybridhrl.agents.learned import LearnedPolicy, architecture, init_networks
from hybridhrl.agents.rule import RulePolicy, tuned_thresholds
from hybridhrl.agents.spec import AgentSpec
from hybridhrl.control.options import option_action
from hybridhrl.env import IntersectionEnv


@pytest.fixture(scope="module")
def scenes():
    """A few go-straight scenes: reset, then 30 steps of the rule (the ego moving)."""
    env = IntersectionEnv("go_straight")
    params = env.default_params
    rule = RulePolicy("go_straight", tuned_thresholds("go_straight"))
    out = []
    for seed in range(3):
        obs, state = env.reset(jax.random.PRNGKey(seed), params)
        rs = rule.init(None, obs, state, params)
        for t in range(30):
            o, rs = rule.act(None, rs, obs, state, params)
            obs, state, *_ = env.step(jax.random.PRNGKey(100 + t), state, o.action, params)
        out.append((obs, state, params))
    return out


def learned(arch, hold=3):
    spec = AgentSpec(architecture=arch, scenario="go_straight", obs_size=24, hidden=(16,),
                     option_hold=hold)
    return LearnedPolicy(nets=init_networks(jax.random.PRNGKey(7), spec), spec=spec)


@pytest.mark.parametrize("arch", ["hybrid2", "hybrid3"])
def test_behavior_layer_drives_the_options_own_controllers(scenes, arch):
    agent = learned(arch)
    pair = pair_with_rule(agent, "behavior")
    act = eqx.filter_jit(LayerPair.act)
    for obs, state, params in scenes:
        ps = pair.init(jax.random.PRNGKey(0), obs, state, params)
        out, ps2 = act(pair, jax.random.PRNGKey(1), ps, obs, state, params)
        whole, held = agent.act(jax.random.PRNGKey(1), agent.init(None, obs, state, params),
                                obs, state, params)
        assert int(out.option) == int(whole.option)  # the agent's own option ...
        assert (int(ps2[0]), int(ps2[1])) == (int(held[0]), int(held[1]))  # ... and hold
        expect = option_action("go_straight", out.option, state, params, agent.spec.ctrl)
        assert jnp.allclose(out.action, expect, atol=1e-6)  # ... driven by its controller (jit)


@pytest.mark.parametrize("arch", ["hybrid2", "hybrid3"])
def test_action_layers_drive_the_rules_options(scenes, arch):
    agent = learned(arch)
    pair = pair_with_rule(agent, "action")
    arch_ = architecture(agent.spec)
    for obs, state, params in scenes:
        ps = pair.init(jax.random.PRNGKey(0), obs, state, params)
        out, _ = pair.act(jax.random.PRNGKey(1), ps, obs, state, params)
        rule_out, _ = pair.rule.act(None, ps[2], obs, state, params)
        assert int(out.option) == int(rule_out.option)
        d = arch_.greedy(agent.spec, agent.nets, obs, rule_out.option)
        expect = arch_.action(agent.spec, d, state, params, agent.spec.ctrl)
        assert jnp.allclose(out.action, expect, atol=1e-6)
    assert pair.name == "hybrid (action layer + rule)" and pair.observation == "paper"


def test_only_a_hierarchical_agent_pairs():
    with pytest.raises(ValueError, match="layers = 'both' must be one of"):
        check_pairable(learned("hybrid2"), "both")
    with pytest.raises(ValueError, match="no behavior layer over action layers"):
        check_pairable(learned("ddqn", hold=1), "behavior")
    with pytest.raises(ValueError, match="'rule' has no behavior layer"):
        check_pairable(RulePolicy("go_straight", tuned_thresholds("go_straight")), "action")
