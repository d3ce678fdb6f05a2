"""The Gymnasium adapter: API conformance, seeding, vector/single equivalence, bad actions,
worker processes (fork refused in one line, spawn works)."""

from __future__ import annotations

import functools
import multiprocessing

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hybridhrl  # noqa: F401  (registers the ids)
from hybridhrl.env import render
from hybridhrl.env.gym import ACTION_LEVELS, ENV_IDS, FORK_MESSAGE, HybridHRLEnv, check_actions

IDS = list(ENV_IDS)


class _EnvCache(dict):
    """Builds each (id, level) env on first use and keeps it: compiling is the slow part."""

    def __missing__(self, key):
        env_id, level = key
        self[key] = gym.make(env_id, action_level=level, render_mode="rgb_array")
        return self[key]


@pytest.fixture(scope="module")
def envs():
    return _EnvCache()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("level", ACTION_LEVELS)
def test_check_env_passes(envs, env_id, level):
    check_env(envs[(env_id, level)].unwrapped, skip_render_check=False)


@pytest.mark.parametrize("level", ACTION_LEVELS)
def test_spaces_match_level(envs, level):
    env = envs[(IDS[0], level)]
    if level == "continuous":
        assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (2,)
    elif level == "behavior":
        assert env.action_space == gym.spaces.Discrete(2)
    else:
        assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n > 2
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", IDS)
def test_seeded_reset_reproduces(envs, env_id):
    env = envs[(env_id, "discrete")]
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=123)
        traj = [obs]
        for t in range(30):
            obs, r, term, trunc, _ = env.step(t % env.action_space.n)
            traj.append(obs)
            if term or trunc:
                break
        runs.append(np.stack(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    other, _ = env.reset(seed=124)
    assert not np.array_equal(other, runs[0][0])


def test_info_has_events_and_layer_rewards(envs):
    env = envs[(IDS[0], "behavior")]
    env.reset(seed=0)
    _, reward, _, _, info = env.step(1)
    for key in ("collision", "off_road", "timeout", "success"):
        assert isinstance(info[key], bool)
    for key in ("reward_behavior", "reward_throttle", "reward_steering", "min_ttc", "jerk_long"):
        assert np.isfinite(info[key])
    assert info["option"] == 1
    assert isinstance(reward, float)


class _Odd:
    """An object that is not a number."""


BOX_MALFORMED = [
    (np.array([0.5 + 1j, 0.0]), "complex"),
    ([0.5 + 0j, 0.0], "complex"),
    ({"throttle": 0.5, "steer": 0.0}, "must be numbers, not dict"),
    ("0.5, 0.0", "must be numbers, not str"),
    (["0.5", "0.0"], "must be numbers; got an array of dtype <U3"),
    (None, "must be numbers, not NoneType"),
    (np.array([0.5, 0.0], dtype=object), "dtype object"),
    ([_Odd(), 0.0], "dtype object"),
    ([[0.5], [0.0, 0.1]], "ragged"),
    ([[0.5, 0.0]], "shape"),
    ([0.5], "shape"),
    (np.array([True, False]), "booleans"),
    ([np.inf, 0.0], "NaN or inf"),
    ([0.0, -np.inf], "NaN or inf"),
    ([np.nan, 0.0], "NaN or inf"),
    ([1.5, 0.0], "out of range"),
    ([0.0, -1.01], "out of range"),
]
DISCRETE_MALFORMED = [
    (1 + 0j, "complex"),
    ({"option": 1}, "not dict"),
    ("1", "not str"),
    (None, "not NoneType"),
    (True, "booleans"),
    (np.array([True]), "booleans"),
    (np.array(1, dtype=object), "dtype object"),
    ([[0], [0, 1]], "ragged"),
    ([1], "single integer"),
    (0.5, "single integer"),
    (np.inf, "NaN or inf"),
    (np.nan, "NaN or inf"),
    (-1, "out of range"),
    (2, "out of range"),
]


@pytest.mark.parametrize("action, words", BOX_MALFORMED,
                         ids=[f"box-{i}" for i in range(len(BOX_MALFORMED))])
def test_malformed_continuous_action_names_the_problem(action, words):
    space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    with pytest.raises(ValueError, match=words):
        check_actions(action, space)


@pytest.mark.parametrize("action, words", DISCRETE_MALFORMED,
                         ids=[f"discrete-{i}" for i in range(len(DISCRETE_MALFORMED))])
def test_malformed_discrete_action_names_the_problem(action, words):
    with pytest.raises(ValueError, match=words):
        check_actions(action, gym.spaces.Discrete(2))


def test_malformed_batches_name_the_problem():
    box = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    for actions, words in ((np.zeros((3, 2), complex), "complex"),
                           ([[0.0, 0.0], [0.0]], "ragged"), (np.zeros((3, 2), bool), "booleans"),
                           ([[0, 0]] * 2 + [None], "not an array of numbers"),
                           (np.zeros((2, 2)), "shape")):
        with pytest.raises(ValueError, match=words):
            check_actions(actions, box, num_envs=3)
    discrete = gym.spaces.Discrete(2)
    with pytest.raises(ValueError, match="NaN or inf"):
        check_actions(np.array([0.0, np.inf, 1.0]), discrete, num_envs=3)
    with pytest.raises(ValueError, match="dtype object"):
        check_actions([0, None, 1], discrete, num_envs=3)
    # Well-formed actions of every accepted kind still pass, converted.
    np.testing.assert_array_equal(check_actions([1, 0], box), np.array([1, 0], np.float32))
    assert check_actions(np.float64(1.0), gym.spaces.Discrete(2)) == 1
    assert check_actions(np.uint8(1), gym.spaces.Discrete(2)).dtype == np.int32


@pytest.mark.parametrize("level", ACTION_LEVELS)
def test_bad_actions_raise_value_error(envs, level):
    env = envs[(IDS[1], level)]
    env.reset(seed=0)
    if level == "continuous":
        bad = [np.array([1.5, 0.0]), np.array([np.nan, 0.0]), np.zeros(3), np.zeros((2, 2)),
               np.array([0.5j, 0.0]), {"a": 1}, None, "0.5"]
    else:
        n = env.action_space.n
        bad = [n, -1, 0.5, np.array([0, 1]), np.nan, 1j, {"a": 1}, None, "1", True]
    for action in bad:
        with pytest.raises(ValueError):
            env.step(action)
    env.step(env.action_space.sample())  # still usable afterwards


def test_unknown_level_and_render_mode_rejected():
    with pytest.raises(ValueError, match="action_level"):
        gym.make(IDS[0], action_level="joystick")
    with pytest.raises(ValueError, match="render_mode"):
        HybridHRLEnv("left_turn", render_mode="human")


def test_render_rgb_array(envs):
    """The frame is the scene: grass in the corner, road at the centre, the ego in its colour
    where it is; the same seed gives the same frame, driving on changes it."""
    env = envs[(IDS[0], "continuous")]
    env.reset(seed=0)
    frame = env.render()
    view = render.DEFAULT_VIEW
    assert frame.shape == (view.height, view.width, 3) and frame.dtype == np.uint8
    assert tuple(frame[0, 0]) == render.GRASS
    assert tuple(frame[view.height // 2, view.width // 2]) == render.ROAD  # the box is empty
    row, col = render.ego_pixel(env.unwrapped.sim_state)
    assert tuple(frame[row, col]) == render.EGO
    assert (frame == np.array(render.EGO, np.uint8)).all(axis=-1).sum() > 50  # a car, not a dot
    env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), frame)
    for _ in range(10):
        env.step(np.array([1.0, 0.0], np.float32))
    moved = env.render()
    assert not np.array_equal(moved, frame)
    assert tuple(moved[render.ego_pixel(env.unwrapped.sim_state)]) == render.EGO


def test_render_without_rgb_array_mode_or_reset_gives_none():
    env = HybridHRLEnv("left_turn")
    assert env.render() is None
    assert HybridHRLEnv("left_turn", render_mode="rgb_array").render() is None  # no reset yet


@pytest.mark.parametrize("level", ["continuous", "behavior"])
def test_vector_env_matches_single_envs(level):
    """B single envs, reset by hand when done, equal the vector env step for step."""
    num, steps, seed = 3, 120, 7
    venv = gym.make_vec(IDS[0], num_envs=num, vectorization_mode="vector_entry_point",
                        action_level=level)
    singles = [gym.make(IDS[0], action_level=level) for _ in range(num)]
    vobs, _ = venv.reset(seed=seed)
    sobs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(vobs, sobs, rtol=1e-5, atol=1e-5)
    rng = np.random.default_rng(0)
    episodes_ended = 0
    for _ in range(steps):
        if level == "continuous":
            # Full throttle, hard right: episodes end off-road within a few seconds.
            acts = rng.uniform([0.5, -1.0], [1.0, -0.6], size=(num, 2)).astype(np.float32)
        else:
            acts = rng.integers(0, 2, size=num)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(acts)
        for i, env in enumerate(singles):
            obs, rew, term, trunc, info = env.step(acts[i])
            assert vterm[i] == term and vtrunc[i] == trunc
            np.testing.assert_allclose(vrew[i], rew, rtol=1e-5, atol=1e-4)
            for key, value in info.items():  # events, signals, option, per-layer rewards
                np.testing.assert_allclose(vinfo[key][i], value, rtol=1e-5, atol=1e-4,
                                           err_msg=key)
            if term or trunc:
                episodes_ended += 1
                np.testing.assert_allclose(vinfo["final_obs"][i], obs, rtol=1e-5, atol=1e-5)
                obs, _ = env.reset()
            np.testing.assert_allclose(vobs[i], obs, rtol=1e-5, atol=1e-5)
    if level == "continuous":
        assert episodes_ended > 0, "random driving should end some episodes (auto-reset path)"


def test_vector_env_bad_actions():
    venv = gym.make_vec(IDS[0], num_envs=2, vectorization_mode="vector_entry_point",
                        action_level="discrete")
    venv.reset(seed=0)
    for bad in (np.array([0, 999]), np.array([0]), np.array([0.5, 1.0]), np.array([0, np.nan])):
        with pytest.raises(ValueError):
            venv.step(bad)
    with pytest.raises(ValueError, match=r"actions\[1\] = 999 is out of range"):
        venv.step(np.array([0, 999]))
    venv.step(np.array([0.0, 3.0]))  # whole floats count as integers


def test_vector_env_bad_continuous_actions():
    venv = gym.make_vec(IDS[1], num_envs=3, vectorization_mode="vector_entry_point",
                        action_level="continuous")
    venv.reset(seed=0)
    good = np.zeros((3, 2), np.float32)
    for bad, message in ((np.zeros((3, 3)), "shape"), (np.zeros(2), "shape"),
                         (np.where([[0, 0], [0, 1], [0, 0]], 1.5, good), r"actions\[1\].*range"),
                         (np.where([[0, 0], [0, 0], [1, 0]], np.nan, good), r"actions\[2\].*NaN")):
        with pytest.raises(ValueError, match=message):
            venv.step(bad)
    venv.step(good)


def test_vector_env_outputs_types_and_final_obs():
    """Numpy arrays of the documented dtypes; final_obs is zero where no episode ended."""
    num = 4
    venv = gym.make_vec(IDS[0], num_envs=num, vectorization_mode="vector_entry_point",
                        action_level="continuous")
    venv.reset(seed=1)
    acts = np.tile(np.array([[1.0, -1.0]], np.float32), (num, 1))  # drives off the road
    for _ in range(80):
        obs, reward, term, trunc, info = venv.step(acts)
        assert obs.shape == (num, venv.single_observation_space.shape[0])
        assert obs.dtype == np.float32 and obs.flags.writeable
        assert reward.shape == (num,) and term.dtype == bool and trunc.dtype == bool
        for key in ("collision", "off_road", "timeout", "success", "stuck"):
            assert info[key].dtype == bool and info[key].shape == (num,)
        assert info["option"].dtype == np.int32
        np.testing.assert_array_equal(info["_final_obs"], term | trunc)
        assert not info["final_obs"][~(term | trunc)].any()
        if (term | trunc).any():
            assert info["final_obs"][term | trunc].any()
            return
    pytest.fail("full throttle and full right steering should end an episode in 8 s")


@pytest.mark.parametrize("space", [gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32),
                                   gym.spaces.Discrete(5)])
def test_check_actions_one_env_is_a_batch_of_one(space):
    """The single env's check and the vector env's check are one rule set."""
    space.seed(0)
    for _ in range(20):
        action = space.sample()
        one = check_actions(action, space)
        batch = check_actions(np.asarray(action)[None], space, num_envs=1)
        assert one.dtype == batch.dtype and one.shape == space.shape
        np.testing.assert_array_equal(batch[0], one)
    bad = np.array([2.0, 0.0]) if isinstance(space, gym.spaces.Box) else 5
    for args in ((bad,), (np.asarray(bad)[None], 1)):
        with pytest.raises(ValueError, match="out of range"):
            check_actions(args[0], space, *args[1:])


def _reset_within(venv, seconds: float, seed: int = 0):
    """venv.reset(seed) that gives up after `seconds` (multiprocessing.TimeoutError)."""
    venv.reset_async(seed=seed)
    return venv.reset_wait(timeout=seconds)


@pytest.mark.filterwarnings("ignore")  # JAX's fork warning, Gymnasium's worker-error logs
def test_async_vector_env_with_fork_refuses_in_one_line_without_hanging():
    """A worker forked after JAX started would deadlock in reset(); it refuses instead, the
    parent gets the RuntimeError, and no worker is left running."""
    make = functools.partial(HybridHRLEnv, "left_turn", action_level="behavior")
    venvs = [gym.vector.AsyncVectorEnv([make, make], context="fork")]
    if multiprocessing.get_context().get_start_method() == "fork":  # Linux before 3.14
        venvs.append(gym.make_vec(IDS[0], num_envs=2, vectorization_mode="async",
                                  action_level="behavior"))
    for venv in venvs:
        try:
            with pytest.raises(RuntimeError) as err:
                _reset_within(venv, 60.0)
            assert str(err.value) == FORK_MESSAGE
        finally:
            venv.close(terminate=True)
        for process in venv.unwrapped.processes:
            process.join(timeout=10)
            assert not process.is_alive()
    assert "\n" not in FORK_MESSAGE
    assert "context='spawn'" in FORK_MESSAGE and "forkserver" in FORK_MESSAGE


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore")
def test_async_vector_env_with_spawn_matches_single_envs(envs):
    """Spawned workers start JAX afresh: reset and step give the single env's values."""
    assert "spawn" in multiprocessing.get_all_start_methods()
    single = envs[(IDS[0], "continuous")]
    make = functools.partial(HybridHRLEnv, "left_turn", action_level="continuous")
    venv = gym.vector.AsyncVectorEnv([make, make], context="spawn",
                                     autoreset_mode="SameStep")
    actions = np.array([[1.0, 0.0], [0.3, -0.2]], np.float32)
    try:
        obs, _ = _reset_within(venv, 120.0, seed=5)
        venv.step_async(actions)
        nobs, reward, term, trunc, _ = venv.step_wait(timeout=120.0)
    finally:
        venv.close()
    for i in range(2):  # sub-env i is seeded 5 + i
        o, _ = single.reset(seed=5 + i)
        np.testing.assert_allclose(obs[i], o, rtol=1e-6, atol=1e-6)
        o, r, te, tr, _ = single.step(actions[i])
        np.testing.assert_allclose(nobs[i], o, rtol=1e-5, atol=1e-5)
        assert reward[i] == pytest.approx(r, abs=1e-4) and (term[i], trunc[i]) == (te, tr)
