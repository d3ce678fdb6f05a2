"""Learned agents behind the Policy interface: greedy decisions, actions, option hold."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents.hybrid2 import ARCHITECTURE as TWO_LAYER
from hybridhrl.agents.hybrid2 import HybridNets2
from hybridhrl.agents.hybrid3 import HybridNets3
from hybridhrl.agents.learned import (
    LearnedPolicy,
    architecture,
    ensemble_networks,
    init_networks,
    spec_from_config,
)
from hybridhrl.agents.networks import bin_values
from hybridhrl.agents.spec import (
    AgentSpec,
    Decision,
    allowed_options,
    greedy_option,
    hold_option,
    mask_options,
)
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
    pol = LearnedPolicy(nets=nets, spec=s)
    ps = pol.init(jax.random.PRNGKey(0), obs, state, params)
    act = eqx.filter_jit(LearnedPolicy.act)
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


@pytest.mark.parametrize("commit", [False, True])
def test_a_committed_go_is_never_left(commit):
    """With `commit` a WAIT chosen after GO is ignored (each N steps still count as a new
    decision); WAIT -> GO is free either way."""
    s = spec("hybrid2", option_hold=2, commit=commit)
    held, left = jnp.int32(0), jnp.int32(0)
    seen = []
    for fresh in [0, 0, 1, 1, 0, 0, 0]:
        held, left, new = hold_option(s, held, left, jnp.int32(fresh))
        seen.append((int(held), bool(new)))
    after_go = [1, 1] if commit else [0, 0]
    assert seen == [(0, True), (0, False), (1, True), (1, False), (after_go[0], True),
                    (after_go[1], False), (1 if commit else 0, True)]


def test_after_go_only_go_may_be_chosen_under_commit():
    free, committed = spec("hybrid2"), spec("hybrid2", commit=True)
    options = jnp.array([0, 1])
    assert allowed_options(free, options).tolist() == [[True, True], [True, True]]
    assert allowed_options(committed, options).tolist() == [[True, True], [False, True]]
    q = jnp.array([[5.0, 1.0], [5.0, 1.0]])
    assert jnp.argmax(mask_options(committed, q, options), axis=-1).tolist() == [0, 1]
    assert jnp.argmax(mask_options(free, q, options), axis=-1).tolist() == [0, 0]
    with pytest.raises(ValueError, match="AgentSpec.commit"):
        AgentSpec(architecture="hybrid3", scenario="go_straight", obs_size=24, commit=True)
    with pytest.raises(ValueError, match="AgentSpec.commit"):
        spec("ddqn", commit=True)


def test_harness_rollout_replays_step_by_step(scene):
    """The evaluation rollout of a learned policy equals a plain Python loop over env.step
    with the same keys (its documented key scheme)."""
    from hybridhrl.evaluate import rollout

    env, params, _, _ = scene
    s = spec("hybrid2")
    pol = LearnedPolicy(nets=init_networks(jax.random.PRNGKey(4), s), spec=s)
    keys = rollout.case_keys(episodes=2)
    rec, trace = rollout.rollout(env, pol, params, keys, trajectory=True)
    step, act = jax.jit(env.step), eqx.filter_jit(pol.act)
    for i in range(2):
        k_reset, k_init, k_run = jax.random.split(keys[i], 3)
        obs, state = env.reset(k_reset, params)
        ps = pol.init(k_init, obs, state, params)
        xs, steps = [], 0
        for t in range(int(params.max_steps)):
            k_act, k_step = jax.random.split(jax.random.fold_in(k_run, t))
            out, ps = act(k_act, ps, obs, state, params)
            obs, state, _, term, trunc, info = step(k_step, state, out.action, params)
            xs.append(float(state.ego.x))
            steps += 1
            if bool(term | trunc):
                break
        assert int(rec.steps[i]) == steps
        np.testing.assert_allclose(np.asarray(trace.x[i, :steps]), xs, rtol=0, atol=1e-5)
        expected = [o for o in rollout.OUTCOMES if bool(getattr(info, o))] or ["timeout"]
        assert rollout.OUTCOMES[int(rec.outcome[i])] == expected[0]


def test_stopping_rule_caps_the_throttle_under_wait_only(scene):
    from hybridhrl.control.options import option_action
    from hybridhrl.control.pid import ControllerParams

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
        a_on = TWO_LAYER.action(on, d, fast, params, ctrl)
        a_off = TWO_LAYER.action(off, d, fast, params, ctrl)
        assert float(a_off[0]) == 1.0
        assert float(a_on[0]) == pytest.approx(min(1.0, cap) if capped else 1.0)
        assert float(a_on[1]) == float(a_off[1])  # steering untouched
    assert cap < 1.0  # WAIT at speed does not accelerate
    # A braking bin is never raised by the cap.
    d = Decision(option=jnp.int32(0), throttle=jnp.int32(0), steer=jnp.int32(4),
                 waypoint=jnp.int32(0))
    assert float(TWO_LAYER.action(on, d, fast, params, ctrl)[0]) == -1.0


def test_ensemble_of_copies_decides_like_the_member():
    spec = AgentSpec("hybrid2", "left_turn", 24, hidden=(16,))
    one = init_networks(jax.random.PRNGKey(0), spec)
    copies = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 3) if eqx.is_array(x) else x, one)
    ens = ensemble_networks(copies)
    for obs in jax.random.normal(jax.random.PRNGKey(1), (8, 24)):
        b = greedy_option(spec, one, obs, 0)
        assert b == greedy_option(spec, ens, obs, 0)
        arch = architecture(spec)
        d1, d2 = arch.greedy(spec, one, obs, b), arch.greedy(spec, ens, obs, b)
        assert (d1.throttle, d1.steer) == (d2.throttle, d2.steer)


def test_spec_from_a_training_config_matches_the_trainer():
    from hybridhrl.train.config import load_preset

    cfg = load_preset("smoke", scenario="go_straight", agent="hybrid3",
                      observation="conflict", option_hold=3)
    s = spec_from_config(cfg.to_dict())
    assert (s.architecture, s.scenario, s.obs_size, s.hidden, s.option_hold) == (
        "hybrid3", "go_straight", 30, (32, 32), 3)
    assert s.grid.lookahead == cfg.network.lookahead and s.stopping_rule
    assert spec_from_config(load_preset("smoke", agent="hybrid2-noheur").to_dict()
                            ).architecture == "hybrid2"


def test_comfort_controller_bounds_the_two_layer_throttle_and_is_in_the_spec(scene):
    """Under `controller: comfort` the throttle bin is the acceleration it commands, moved at
    most jerk_limit * dt from the ego's last one and capped at accel_limit; a rollout of fresh
    networks commands no acceleration change above 3 m/s^3."""
    from hybridhrl.control.pid import CONTROLLERS
    from hybridhrl.evaluate import rollout
    from hybridhrl.train.config import load_preset

    env, params, _, state = scene
    comfort = spec("hybrid2", controller="comfort")
    assert comfort.ctrl == CONTROLLERS["comfort"]
    cfg = load_preset("smoke", agent="hybrid2", controller="comfort").to_dict()
    assert spec_from_config(cfg).controller == "comfort"
    old = {k: v for k, v in cfg.items() if k != "controller"}  # written before the field
    assert spec_from_config(old).controller == "paper"
    with pytest.raises(ValueError, match="AgentSpec.controller"):
        spec("hybrid2", controller="smooth")
    d = Decision(option=jnp.int32(1), throttle=jnp.int32(8), steer=jnp.int32(4),
                 waypoint=jnp.int32(0))
    rest = eqx.tree_at(lambda s: s.ego.accel, state, jnp.float32(0.0))
    full = TWO_LAYER.action(comfort, d, rest, params, comfort.ctrl)
    assert float(full[0]) * params.ego.max_accel == pytest.approx(0.3)  # 3 m/s^3 x 0.1 s
    pol = LearnedPolicy(nets=init_networks(jax.random.PRNGKey(5), comfort), spec=comfort)
    _, trace = rollout.rollout(env, pol, params, rollout.case_keys(episodes=2), trajectory=True)
    v, alive, dt = np.asarray(trace.speed), np.asarray(trace.alive), float(params.dt)
    jerk = np.abs(np.diff(v, n=2, axis=1)) / dt**2  # speed's second difference
    # A stop ends the braking at once (no bound there): judge the steps while moving.
    judged = alive[:, 2:] & (v[:, :-2] > 0.5) & (v[:, 1:-1] > 0.5) & (v[:, 2:] > 0.5)
    assert judged.sum() > 20
    assert np.max(np.where(judged, jerk, 0.0)) <= 3.0 + 1e-2


def test_three_layer_greedy_keeps_the_options_waypoint_within_the_margin():
    """`WaypointGrid.margin`: the greedy trajectory choice is the argmax where it beats the
    option's own waypoint by more than the margin, and that waypoint otherwise."""
    import dataclasses

    from hybridhrl.control.waypoints import default_waypoint

    plain = spec("hybrid3")
    nets = init_networks(jax.random.PRNGKey(5), plain)
    arch = architecture(plain)
    obs = jax.random.normal(jax.random.PRNGKey(6), (64, 24))
    own = default_waypoint(plain.grid)

    def picks(s, option):
        return np.asarray(jax.vmap(lambda o: arch.greedy(s, nets, o, option).waypoint)(obs))

    for option in (0, 1):
        q = np.asarray(jax.vmap(lambda o, opt=option: nets.trajectory(o, opt))(obs))
        gain = q.max(axis=1) - q[:, own]
        margin = float(np.median(gain[gain > 0]))  # half the states switch, half do not
        s = dataclasses.replace(plain, grid=dataclasses.replace(plain.grid, margin=margin))
        expect = np.where(gain > margin, q.argmax(axis=1), own)
        np.testing.assert_array_equal(picks(s, option), expect)
        np.testing.assert_array_equal(picks(plain, option), q.argmax(axis=1))
        assert 0 < (expect == own).sum() < len(expect)
    config = {"agent": "hybrid3", "scenario": "go_straight", "observation": "paper",
              "option_hold": 5, "stopping_rule": False,
              "network": {"hidden": [16], "throttle_bins": 9, "steer_bins": 9,
                          "lateral_offsets": [-1.0, 0.0, 1.0], "speed_levels": [0.5, 1.0],
                          "lookahead": 8.0}}
    assert spec_from_config(config).grid.margin == 0.0  # a checkpoint from before the field
    config["network"]["waypoint_margin"] = 0.3
    assert spec_from_config(config).grid.margin == 0.3


def test_greedy_behavior_layer_keeps_its_held_option_within_the_margin(scene):
    """`AgentSpec.option_margin`: the greedy behavior layer leaves the option it held only
    for one whose Q-value beats the held one's by more than the margin; with 0 it is the
    argmax whatever it held. The policy's state carries the held option from step to step,
    and a checkpoint's config gives the margin (0 for one from before the field)."""
    import dataclasses

    plain = spec("hybrid2")
    nets = init_networks(jax.random.PRNGKey(7), plain)
    obs = jax.random.normal(jax.random.PRNGKey(8), (64, 24))
    q = np.asarray(jax.vmap(nets.behavior)(obs))
    for held in (0, 1):
        gain = q.max(axis=1) - q[:, held]
        margin = float(np.median(gain[gain > 0]))
        s = dataclasses.replace(plain, option_margin=margin)
        got = np.asarray(jax.vmap(lambda o, h=held, s=s: greedy_option(s, nets, o, h))(obs))
        np.testing.assert_array_equal(got, np.where(gain > margin, q.argmax(axis=1), held))
        assert 0 < (got == held).sum() < len(got)  # some states keep it, some leave it
        plain_got = jax.vmap(lambda o, h=held: greedy_option(plain, nets, o, h))(obs)
        np.testing.assert_array_equal(np.asarray(plain_got), q.argmax(axis=1))
    # Through the policy, in a scene: its best option beats the other by `gain`; holding the
    # other, it keeps it under a larger margin and takes the best under a smaller one
    # (option_hold 1: a new decision every step), and its state carries what it drove.
    _, params, scene_obs, state = scene
    qs = np.asarray(nets.behavior(scene_obs))
    best, other = int(qs.argmax()), int(qs.argmin())
    gain = float(qs[best] - qs[other])
    assert gain > 0
    for margin, expect in ((2.0 * gain, other), (0.5 * gain, best)):
        pol = LearnedPolicy(nets=nets, spec=dataclasses.replace(plain, option_margin=margin))
        out, (held, _) = pol.act(jax.random.PRNGKey(0), (jnp.int32(other), jnp.int32(0)),
                                 scene_obs, state, params)
        assert (int(out.option), int(held)) == (expect, expect)
    config = {"agent": "hybrid2", "scenario": "left_turn", "observation": "paper",
              "option_hold": 5, "stopping_rule": False,
              "network": {"hidden": [16], "throttle_bins": 9, "steer_bins": 9,
                          "lateral_offsets": [0.0], "speed_levels": [1.0], "lookahead": 8.0}}
    assert spec_from_config(config).option_margin == 0.0
    config["network"]["option_margin"] = 0.25
    assert spec_from_config(config).option_margin == 0.25
