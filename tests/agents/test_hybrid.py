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
