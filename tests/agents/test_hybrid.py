"""Learned agents behind the Policy interface: greedy decisions, actions, option hold."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

from hybridhrl.agents.hybrid import (
    AgentSpec,
    HybridNets2,
    HybridNets3,
    HybridPolicy,
    hold_option,
    init_networks,
)
from hybridhrl.agents.networks import bin_values
from hybridhrl.env import IntersectionEnv


@pytest.fixture(scope="module")
def scene():
    env = IntersectionEnv("left_turn")
    params = env.default_params
    obs, state = env.reset(jax.random.PRNGKey(0), params)
    return env, params, obs, state


def spec(arch, **kw):
    return AgentSpec(architecture=arch, scenario="left_turn", obs_size=24, hidden=(16,), **kw)


def test_network_kinds():
    k = jax.random.PRNGKey(0)
    assert isinstance(init_networks(k, spec("hybrid2")), HybridNets2)
    n3 = init_networks(k, spec("hybrid3"))
    assert isinstance(n3, HybridNets3)
    assert n3.trajectory(jnp.zeros(24), 0).shape == (spec("hybrid3").num_waypoints,)
    nd = init_networks(k, spec("ddqn", throttle_bins=5, steer_bins=7))
    assert nd.q(jnp.zeros(24)).shape == (35,)
    with pytest.raises(ValueError, match="architecture"):
        spec("ppo")


@pytest.mark.parametrize("arch", ["hybrid2", "hybrid3", "ddqn"])
def test_policy_act_is_greedy_and_in_range(scene, arch):
    env, params, obs, state = scene
    s = spec(arch)
    nets = init_networks(jax.random.PRNGKey(3), s)
    pol = HybridPolicy(nets=nets, spec=s)
    ps = pol.init(jax.random.PRNGKey(0), obs, state, params)
    act = eqx.filter_jit(HybridPolicy.act)
    out, ps2 = act(pol, jax.random.PRNGKey(1), ps, obs, state, params)
    assert out.action.shape == (2,)
    assert bool(jnp.all(jnp.abs(out.action) <= 1.0))
    if arch == "ddqn":
        assert int(out.option) == -1
        j = int(jnp.argmax(nets.q(obs)))
        assert float(out.action[0]) == float(bin_values(9)[j // 9])
        assert float(out.action[1]) == float(bin_values(9)[j % 9])
    else:
        assert int(out.option) == int(jnp.argmax(nets.behavior(obs)))
    if arch == "hybrid2":
        b = out.option
        assert float(out.action[0]) == float(bin_values(9)[jnp.argmax(nets.throttle(obs, b))])
        assert float(out.action[1]) == float(bin_values(9)[jnp.argmax(nets.steer(obs, b))])
    if arch == "hybrid3":
        assert int(out.waypoint) == int(jnp.argmax(nets.trajectory(obs, out.option)))
    # Deterministic: the key does not matter for a greedy policy.
    out2, _ = act(pol, jax.random.PRNGKey(9), ps, obs, state, params)
    assert jnp.array_equal(out.action, out2.action)


def test_option_hold():
    s = spec("hybrid2", option_hold=3)
    held, left = jnp.int32(0), jnp.int32(0)
    seen = []
    for fresh in [1, 0, 0, 0, 1, 1]:
        opt, left, new = hold_option(s, held, left, jnp.int32(fresh))
        held = opt
        seen.append((int(opt), bool(new)))
    assert seen == [(1, True), (1, False), (1, False), (0, True), (0, False), (0, False)]


def test_rollout_with_harness(scene):
    from hybridhrl.evaluate import rollout

    env, params, _, _ = scene
    s = spec("hybrid2")
    pol = HybridPolicy(nets=init_networks(jax.random.PRNGKey(4), s), spec=s)
    rec, _ = rollout.rollout(env, pol, params, rollout.case_keys(episodes=3))
    assert rec.steps.shape == (3,) and bool(jnp.all(rec.steps >= 1))


def test_stopping_rule_caps_the_throttle_under_wait_only(scene):
    from hybridhrl.agents.hybrid import Decision, decision_action
    from hybridhrl.agents.pid import ControllerParams
    from hybridhrl.agents.rule import option_action

    env, params, obs, state = scene
    ctrl = ControllerParams()
    # The ego at 8 m/s on its approach: WAIT's controller does not accelerate.
    fast = eqx.tree_at(lambda s: s.ego.speed, state, jnp.float32(8.0))
    cap = float(option_action("left_turn", 0, fast, params, ctrl)[0])
    full = jnp.int32(8)  # the largest throttle bin (+1)
    on, off = spec("hybrid2", stopping_rule=True), spec("hybrid2")
    for option, capped in ((0, True), (1, False)):
        d = Decision(option=jnp.int32(option), throttle=full, steer=jnp.int32(4),
                     waypoint=jnp.int32(0))
        a_on = decision_action(on, d, fast, params, ctrl)
        a_off = decision_action(off, d, fast, params, ctrl)
        assert float(a_off[0]) == 1.0
        assert float(a_on[0]) == pytest.approx(min(1.0, cap) if capped else 1.0)
        assert float(a_on[1]) == float(a_off[1])  # steering untouched
    assert cap < 1.0  # WAIT at speed does not accelerate
    # A braking bin is never raised by the cap.
    d = Decision(option=jnp.int32(0), throttle=jnp.int32(0), steer=jnp.int32(4),
                 waypoint=jnp.int32(0))
    assert float(decision_action(on, d, fast, params, ctrl)[0]) == -1.0
