"""The Gymnasium envs pickle with the standard library's pickle: an unpickled env (its compiled
functions built again on load) steps on exactly as the original does. Small shapes (3 vehicle
slots) keep the compiles short."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from hybridhrl.env.gym import HybridHRLEnv, HybridHRLVectorEnv  # noqa: E402

SLOTS = 3


def _assert_same(a, b):
    for x, y in zip(a, b, strict=True):
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            for k in x:
                np.testing.assert_array_equal(x[k], y[k], err_msg=k)
        else:
            np.testing.assert_array_equal(x, y)


def test_single_env_pickles_and_steps_on_identically():
    env = HybridHRLEnv("go_straight", action_level="behavior", max_vehicles=SLOTS,
                       density=20.0)
    env.reset(seed=3)
    for t in range(3):
        env.step(t % 2)
    copy = pickle.loads(pickle.dumps(env))
    assert copy is not env and copy._core is not env._core
    assert copy.params.scene.density == 20.0 and copy.action_space == env.action_space
    np.testing.assert_array_equal(copy.sim_state.ego.x, env.sim_state.ego.x)
    for t in range(4):
        _assert_same(env.step(t % 2), copy.step(t % 2))
    # A fresh reset without a seed draws from the pickled generator: the same episode.
    _assert_same(env.reset(), copy.reset())


def test_unreset_env_pickles():
    env = HybridHRLEnv("left_turn", action_level="behavior", max_vehicles=SLOTS)
    copy = pickle.loads(pickle.dumps(env))
    with pytest.raises(RuntimeError, match="reset"):
        copy.step(0)


def test_vector_env_pickles_and_steps_on_identically():
    venv = HybridHRLVectorEnv(2, "left_turn", action_level="behavior", max_vehicles=SLOTS)
    venv.reset(seed=11)
    venv.step(np.array([1, 0]))
    copy = pickle.loads(pickle.dumps(venv))
    assert copy.num_envs == 2 and copy.action_space == venv.action_space
    for t in range(4):
        acts = np.array([t % 2, 1])
        _assert_same(venv.step(acts), copy.step(acts))
