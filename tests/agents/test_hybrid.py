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
    ensemble_networks,
    greedy_low,
    greedy_option,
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


def _on_turn(state, params, s_front, speed):
    """`state` with the ego on its turn path, front bumper at arc length `s_front` [m]."""
    from agent_scenes import with_ego

    from hybridhrl.agents.options import layout_of
    from hybridhrl.scenarios.left_turn import EGO_ROUTE
    from hybridhrl.sim.layout import pose_on_route

    layout = layout_of(params)
    x, y, h = pose_on_route(layout.routes, jnp.int32(EGO_ROUTE),
                            jnp.float32(s_front - 0.5 * params.ego.length))
    return with_ego(state, x, y, h, jnp.float32(speed))


def test_turn_is_committed_between_the_last_stopping_point_and_the_far_lane(scene):
    from hybridhrl.agents import options
    from hybridhrl.scenarios import left_turn as lt

    _, params, _, state = scene
    layout = options.layout_of(params)
    s_line, s_box = (float(v) for v in options.wait_stop_points(layout))
    far = float(lt.ego_conflict_s(layout, 1))
    committed = lambda s, v: bool(options.committed(  # noqa: E731
        "left_turn", _on_turn(state, params, s, v), params))
    assert not committed(s_line - 10.0, 5.0)  # can stop at the stop line
    assert not committed(s_box - 0.2, 0.0)  # standing at the in-box stopping point
    assert committed(s_box + 2.0, 4.0)  # past every stopping point, inside the lanes
    assert committed(s_box - 1.0, 8.0)  # too fast to stop at the box point (32 m/s^2)
    beyond = far + params.ego.length + 0.5 * layout.lane_width + lt.CLEARED_MARGIN + 1.0
    assert not committed(beyond, 6.0)  # the far oncoming lane is cleared
    gs_env = IntersectionEnv("go_straight")
    _, gs_state = gs_env.reset(jax.random.PRNGKey(0), gs_env.default_params)
    assert not bool(options.committed("go_straight", gs_state, gs_env.default_params))


def test_commit_rule_raises_the_learned_speed_only_while_committed(scene):
    from hybridhrl.agents import options
    from hybridhrl.agents.hybrid import Decision, decision_action
    from hybridhrl.agents.pid import ControllerParams
    from hybridhrl.agents.rule import option_action

    _, params, _, state = scene
    ctrl = ControllerParams()
    s_box = float(options.wait_stop_points(options.layout_of(params))[1])
    inside = _on_turn(state, params, s_box + 2.0, 2.0)  # committed, slower than GO's profile
    before = _on_turn(state, params, s_box - 10.0, 2.0)
    floor = float(option_action("left_turn", 1, inside, params, ctrl)[0])
    assert floor > -1.0
    brake = jnp.int32(0)  # the hardest braking bin (-1)
    on, off = spec("hybrid2", commit_rule=True), spec("hybrid2")
    for option in (0, 1):
        d = Decision(option=jnp.int32(option), throttle=brake, steer=jnp.int32(4),
                     waypoint=jnp.int32(0))
        assert float(decision_action(off, d, inside, params, ctrl)[0]) == -1.0
        assert float(decision_action(on, d, inside, params, ctrl)[0]) == pytest.approx(floor)
        assert float(decision_action(on, d, before, params, ctrl)[0]) == -1.0
    # A throttle above the floor is kept.
    d = Decision(option=jnp.int32(1), throttle=jnp.int32(8), steer=jnp.int32(4),
                 waypoint=jnp.int32(0))
    assert float(decision_action(on, d, inside, params, ctrl)[0]) == 1.0
    # Three-layer: the speed-0 waypoint is raised to GO's profile speed inside, kept before.
    on3, off3 = spec("hybrid3", commit_rule=True), spec("hybrid3")
    stop = jnp.int32(on3.grid.speed_levels.index(0.0))  # offset -1, speed factor 0
    d = Decision(option=jnp.int32(1), throttle=jnp.int32(0), steer=jnp.int32(0), waypoint=stop)
    assert float(decision_action(on3, d, inside, params, ctrl)[0]) > float(
        decision_action(off3, d, inside, params, ctrl)[0])
    assert jnp.array_equal(decision_action(on3, d, before, params, ctrl),
                           decision_action(off3, d, before, params, ctrl))


def test_ensemble_of_copies_decides_like_the_member():
    spec = AgentSpec("hybrid2", "left_turn", 24, hidden=(16,))
    one = init_networks(jax.random.PRNGKey(0), spec)
    copies = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 3) if eqx.is_array(x) else x, one)
    ens = ensemble_networks(copies)
    for obs in jax.random.normal(jax.random.PRNGKey(1), (8, 24)):
        b = greedy_option(one, obs)
        assert b == greedy_option(ens, obs)
        d1, d2 = greedy_low(spec, one, obs, b), greedy_low(spec, ens, obs, b)
        assert (d1.throttle, d1.steer) == (d2.throttle, d2.steer)
