"""The gymnax adapter: conventions (spaces, auto reset, determinism, jit/vmap), every id and
action level, the Gymnasium env's mapping and reward, bad options, and rejax PPO training
through it. Envs use the smallest static shapes (3 vehicle slots) to keep compiles short."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("gymnax")

from gymnax.environments import environment, spaces  # noqa: E402

from hybridhrl.env import gymnax as hgx  # noqa: E402
from hybridhrl.env.gym_registration import ENV_IDS  # noqa: E402
from hybridhrl.env.levels import ACTION_LEVELS, OBS_BOUND  # noqa: E402

IDS = list(ENV_IDS)
SLOTS = 3  # background-vehicle slots: the fewest the paper observation (3 targets) reads
STEPS = 7
NUM_ENVS = 2


_PROGRAMS: dict = {}


def _rollout(env, params, key, steps=STEPS, num_envs=NUM_ENVS):
    """Jitted: reset `num_envs` envs, then `steps` vmapped steps of random actions.
    Returns (first obs (B, D), per-step (obs, reward, done, info, state.step), actions).

    The compiled program is shared by the tests (compiling is the slow part): it is keyed by
    what `step` and `reset` compute (id, config, level, reward layer), with `params` an
    argument, so envs that differ only in their EnvParams options share it."""
    program = (env.env_id, env.env.config, env.level, env.reward_layer, steps, num_envs)
    if program not in _PROGRAMS:
        _PROGRAMS[program] = jax.jit(_make_run(env, steps, num_envs))
    return _PROGRAMS[program](key, params)


def _make_run(env, steps, num_envs):
    def run(key, params):
        space = env.action_space(params)
        k_reset, k_run = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(
            jax.random.split(k_reset, num_envs), params)

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            actions = jax.vmap(space.sample)(jax.random.split(k_act, num_envs))
            obs, state, reward, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_step, num_envs), state, actions, params)
            return state, (obs, reward, done, info, state.step, actions)

        _, out = jax.lax.scan(body, state, jax.random.split(k_run, steps))
        return obs, out

    return run


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("level", ACTION_LEVELS)
def test_every_id_and_level_steps_under_jit_and_vmap(env_id, level):
    env, params = hgx.make(env_id, action_level=level, max_vehicles=SLOTS)
    assert isinstance(env, environment.Environment)
    assert env.name == env_id and env.action_level == level
    assert params.max_steps_in_episode == params.world.max_steps == 600
    act_space, obs_space = env.action_space(params), env.observation_space(params)
    if level == "continuous":
        assert isinstance(act_space, spaces.Box) and act_space.shape == (2,)
        assert env.num_actions == 2
    else:
        assert isinstance(act_space, spaces.Discrete) and act_space.n == env.num_actions
        assert env.num_actions == {"discrete": 81, "behavior": 2, "waypoint": 40}[level]
    assert obs_space.shape == (24,) and obs_space.low == -OBS_BOUND

    obs0, (obs, reward, done, info, step, _) = _rollout(env, params, jax.random.PRNGKey(0))
    assert obs0.shape == (NUM_ENVS, 24) and obs.shape == (STEPS, NUM_ENVS, 24)
    assert obs.dtype == jnp.float32 and reward.dtype == jnp.float32
    assert bool(obs_space.contains(obs0)) and bool(obs_space.contains(obs))
    assert reward.shape == done.shape == (STEPS, NUM_ENVS) and done.dtype == jnp.bool_
    assert np.isfinite(np.asarray(reward)).all()
    layer = hgx.LEVEL_REWARD[level]
    np.testing.assert_array_equal(reward, info[f"reward_{layer}"])
    for key in ("collision", "success", "timeout", "forced_brake", "min_ttc", "jerk_long",
                "reward_behavior", "reward_throttle", "reward_steering", "reward_trajectory",
                "reward_default", "option", "terminated", "truncated", "discount"):
        assert info[key].shape == (STEPS, NUM_ENVS), key
    expected_option = {"continuous": 0, "discrete": 0}
    if level in expected_option:  # flat levels report the conservative option
        assert (np.asarray(info["option"]) == 0).all()
    # No episode of a few steps ends here: the state's step counter counts up.
    assert not np.asarray(done).any()
    np.testing.assert_array_equal(step[:, 0], np.arange(1, STEPS + 1))


def test_auto_reset_at_the_time_limit():
    env, params = hgx.make(IDS[0], action_level="behavior", max_vehicles=SLOTS, max_steps=3)
    assert params.max_steps_in_episode == 3
    _, (obs, _, done, info, step, _) = _rollout(env, params, jax.random.PRNGKey(1))
    done, step = np.asarray(done), np.asarray(step)
    # Steps 3 and 6 end the episode by truncation (a timeout); the returned state is the new
    # episode's (step counter 0) and its obs a fresh reset's.
    np.testing.assert_array_equal(done[:, 0], [0, 0, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(step[:, 0], [1, 2, 0, 1, 2, 0, 1])
    truncated, terminated = np.asarray(info["truncated"]), np.asarray(info["terminated"])
    np.testing.assert_array_equal(truncated, done)
    assert not terminated.any() and np.asarray(info["timeout"])[done].all()
    np.testing.assert_array_equal(np.asarray(info["discount"]), 1.0)  # truncation bootstraps


def test_reset_after_done_is_the_reset_of_the_step_key():
    env, params = hgx.make(IDS[0], action_level="behavior", max_vehicles=SLOTS, max_steps=1)
    key = jax.random.PRNGKey(5)
    _, state = env.reset(jax.random.PRNGKey(4), params)
    obs, state_after, _, done, _ = env.step(key, state, 0, params)
    assert bool(done)
    _, key_reset = jax.random.split(key)  # gymnax: step splits its key (step, reset)
    obs_reset, state_reset = env.reset(key_reset, params)
    np.testing.assert_array_equal(obs, obs_reset)
    np.testing.assert_array_equal(state_after.ego.x, state_reset.ego.x)


def test_deterministic_in_the_key():
    env, params = hgx.make(IDS[1], action_level="discrete", max_vehicles=SLOTS)
    a = _rollout(env, params, jax.random.PRNGKey(3))
    b = _rollout(env, params, jax.random.PRNGKey(3))
    c = _rollout(env, params, jax.random.PRNGKey(4))
    jax.tree_util.tree_map(np.testing.assert_array_equal, a, b)
    assert not np.array_equal(a[0], c[0])


def test_matches_the_gymnasium_env_step_for_step():
    """Same scene, same step key: the gymnax step is the Gymnasium env's (obs, reward, flags,
    per-layer rewards), both decoding the level through `env.levels.ActionLevel`. Equal up to
    float rounding: the Gymnasium env compiles its EnvParams in as constants, the gymnax env
    takes them as an argument, and XLA folds the constants (an obs entry differs by 1 ulp)."""
    pytest.importorskip("gymnasium")
    from hybridhrl.env.gym import HybridHRLEnv

    gym_env = HybridHRLEnv(scenario="go_straight", action_level="behavior",
                           max_vehicles=SLOTS, density=30.0)
    env, params = hgx.make("hybridhrl/GoStraight-v0", action_level="behavior",
                           max_vehicles=SLOTS, density=30.0, reward_layer="default")
    core = gym_env._core
    chain = jax.random.PRNGKey(9)
    chain, obs_g, state = core.reset_fn(chain)
    obs, state_x = env.reset(jax.random.split(jax.random.PRNGKey(9))[1], params)
    close = {"rtol": 1e-5, "atol": 1e-5}
    np.testing.assert_allclose(obs, obs_g, **close)
    step_env = jax.jit(env.step_env)
    for t in range(5):
        action = t % 2
        k_step = jax.random.split(chain)[1]  # the key the Gymnasium core steps with
        chain, obs_g, state, reward_g, term_g, trunc_g, info_g = core.step_fn(chain, state,
                                                                              action)
        obs, state_x, reward, done, info = step_env(k_step, state_x, action, params)
        np.testing.assert_allclose(obs, obs_g, **close)
        np.testing.assert_allclose(reward, reward_g, **close)
        assert bool(done) == bool(term_g | trunc_g)
        for key in ("reward_behavior", "reward_throttle", "reward_steering"):
            np.testing.assert_allclose(info[key], info_g[key], **close, err_msg=key)
        for key in ("option", "collision", "forced_brake", "success"):
            np.testing.assert_array_equal(info[key], info_g[key], err_msg=key)


def test_options_set_the_world_and_equal_options_hash_equal():
    env, params = hgx.make(IDS[0], action_level="behavior", density=12.0,
                           forced_brake_is_collision=True, **{"idm.max_accel": 2.0})
    w = params.world
    assert w.scene.density == 12.0 and w.forced_brake_is_collision is True
    assert w.traffic.idm.max_accel == 2.0
    assert env.default_params.world.scene.density == 12.0  # rejax reads default_params
    same, _ = hgx.make(IDS[0], action_level="behavior", density=12.0,
                       forced_brake_is_collision=True, **{"idm.max_accel": 2.0})
    other, _ = hgx.make(IDS[0], action_level="behavior", density=13.0)
    assert same == env and hash(same) == hash(env) and other != env
    _, plain = hgx.make(IDS[0])
    assert plain.world.scene.density == 10.0  # the calibrated default


def test_action_repeat_holds_the_action_sums_rewards_and_stops_at_the_end():
    """A step of action_repeat=3 is three env steps (one key each, split from the step's key)
    with their rewards summed; once an inner step ends the episode, the rest are masked."""
    rep, params = hgx.make(IDS[1], action_level="behavior", action_repeat=3)
    one, _ = hgx.make(IDS[1], action_level="behavior")
    assert rep != one and "action_repeat=3" in repr(rep)
    _, state = jax.jit(one.reset_env)(jax.random.PRNGKey(0), params)
    key = jax.random.PRNGKey(1)
    rep_step, one_step = jax.jit(rep.step_env), jax.jit(one.step_env)  # compiled once each
    obs3, state3, reward3, done3, info3 = rep_step(key, state, 1, params)
    st, total = state, 0.0
    for k in jax.random.split(key, 3):
        obs, st, reward, done, info = one_step(k, st, 1, params)
        total += float(reward)
    assert int(state3.step) == int(state.step) + 3 and not bool(done3)
    np.testing.assert_allclose(reward3, total, rtol=1e-5)
    np.testing.assert_allclose(obs3, obs, rtol=1e-5, atol=1e-5)
    # The ego one step from the time limit: the first inner step ends the episode.
    last = jnp.asarray(params.world.max_steps - 1, state.step.dtype)
    late = eqx.tree_at(lambda s: s.step, state, last)
    obs_e, state_e, reward_e, done_e, info_e = one_step(key, late, 1, params)
    out = rep_step(key, late, 1, params)
    assert bool(done_e) and bool(out[3]) and int(out[1].step) == int(state_e.step)
    np.testing.assert_allclose(out[2], reward_e, rtol=1e-6)
    with pytest.raises(ValueError, match="action_repeat = 0 must be an integer >= 1"):
        hgx.make(IDS[1], action_level="behavior", action_repeat=0)


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"env_id": "hybridhrl/RightTurn-v0"}, "env_id"),
    ({"densty": 3.0}, "densty"),
    ({"density": -1.0}, "density"),
    ({"density": "dense"}, "density"),
    ({"density": np.array([10.0, 20.0])}, "density"),
    ({"action_level": "steering"}, "action_level"),
    ({"throttle_bins": 1, "action_level": "discrete"}, "throttle_bins"),
    ({"reward_layer": "ego"}, "reward_layer"),
    ({"observation": "lidar"}, "observation"),
    ({"max_vehicles": 1}, "max_vehicles"),
    ({"render_mode": "rgb_array"}, "render_mode"),
])
def test_bad_options_raise_value_error_naming_them(kwargs, words):
    kwargs = {"env_id": IDS[0], **kwargs}
    with pytest.raises(ValueError, match=words):
        hgx.make(kwargs.pop("env_id"), **kwargs)


@pytest.mark.slow
def test_rejax_ppo_trains_through_the_adapter():
    """rejax PPO trains 2^16 behavior-level steps through the adapter (tiny network, 64 envs:
    one compile of about 50 s, a few seconds of running) and learns: its critic's values at
    the last observations rise towards the returns' scale, its policy's entropy falls, and
    the trained policy acts. (Beating a random policy's return is not measurable in 2^16
    steps: 64 episodes of each differ by less than their noise.)"""
    rejax = pytest.importorskip("rejax")
    # The behavior layer's hybrid reward, with which the thresholds below were measured (the
    # level's default is the scalar default reward).
    env, params = hgx.make(IDS[0], action_level="behavior", max_vehicles=SLOTS,
                           reward_layer="behavior")
    total = 2**16
    algo = rejax.PPO.create(env=env, env_params=params, total_timesteps=total,
                            eval_freq=total, skip_initial_evaluation=True, num_envs=64,
                            num_steps=64, num_epochs=2, num_minibatches=2, learning_rate=1e-3,
                            agent_kwargs={"hidden_layer_sizes": (16,), "activation": "relu"})
    # rejax's own callback would run 128 episodes of 600 steps (a second compile of the env).
    algo = algo.replace(eval_callback=lambda algo, ts, rng: jnp.zeros(()))
    key = jax.random.PRNGKey(0)
    ts0 = algo.init_state(key)
    ts, _ = jax.jit(algo.train)(key)
    assert int(ts.global_step) == total
    leaves = jax.tree_util.tree_leaves((ts.actor_ts.params, ts.critic_ts.params))
    assert leaves and all(np.isfinite(np.asarray(x)).all() for x in leaves)

    obs = ts.last_obs  # (64, 24): mid-episode observations of the trained policy's envs

    def stats(state):
        value = algo.critic.apply(state.critic_ts.params, obs)
        _, entropy = algo.actor.apply(state.actor_ts.params, obs, jnp.zeros(len(obs), jnp.int32),
                                      method="log_prob_entropy")
        return float(jnp.mean(value)), float(jnp.mean(entropy))

    (v0, h0), (v1, h1) = stats(ts0), stats(ts)
    assert np.isfinite([v0, h0, v1, h1]).all()
    assert v1 > v0 + 0.3, (v0, v1)  # measured: 0.36 -> 1.25
    assert h1 < h0 - 0.02, (h0, h1)  # measured: 0.659 -> 0.566 (ln 2 = 0.693 is uniform)
    act = jax.jit(jax.vmap(algo.make_act(ts)))
    actions = np.asarray(act(obs, jax.random.split(jax.random.PRNGKey(1), len(obs))))
    assert actions.shape == (len(obs),) and set(actions.tolist()) <= {0, 1}
