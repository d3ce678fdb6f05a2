"""Batched no-reset rollouts: deterministic, frozen after the end, sums match a step loop."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents.rule import RulePolicy
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.env.rewards import hybrid_reward
from hybridhrl.evaluate.comfort import comfort_sample, episode_extremes
from hybridhrl.evaluate.rollout import TIMEOUT, case_keys, rollout
from hybridhrl.evaluate.seeds import EVAL_SEED, RESERVED_SEEDS, TRAIN_SEED_OFFSET, train_seed

STEPS = 60
# Every rollout of this file is one of two compiled programs: 6 episodes, or a trajectory in
# chunks of 4 (the first keys of a seed do not depend on how many are drawn).


@pytest.fixture(scope="module")
def setup():
    env = IntersectionEnv("left_turn")
    params = default_params("left_turn", max_steps=STEPS)
    return env, params, RulePolicy("left_turn")


def _np(rec):
    return {k: np.asarray(getattr(rec, k)) for k in rec.__dataclass_fields__}


def test_same_seed_same_records_and_other_seed_differs(setup):
    env, params, policy = setup
    a, _ = rollout(env, policy, params, case_keys(EVAL_SEED, 6))
    a2, _ = rollout(env, policy, params, case_keys(EVAL_SEED, 6))
    b, tr = rollout(env, policy, params, case_keys(EVAL_SEED, 6), trajectory=True, chunk=4)
    c, _ = rollout(env, policy, params, case_keys(EVAL_SEED + 1, 6))
    ra, ra2, rb, rc = _np(a), _np(a2), _np(b), _np(c)
    for k in ra:
        np.testing.assert_array_equal(ra[k], ra2[k], err_msg=k)  # bit for bit
        # Another batch shape may reorder float sums (an ulp); the outcomes are the same.
        np.testing.assert_allclose(ra[k], rb[k], rtol=1e-5, atol=1e-4, err_msg=k)
    np.testing.assert_array_equal(ra["outcome"], rb["outcome"])
    np.testing.assert_array_equal(ra["steps"], rb["steps"])
    assert not np.array_equal(ra["ret"], rc["ret"])
    # Frozen after the end: the trace stops moving once the episode is over.
    alive = np.asarray(tr.alive)
    assert alive.shape == (6, STEPS)
    np.testing.assert_array_equal(alive.sum(axis=1), ra["steps"])
    x = np.asarray(tr.x)
    for i in range(6):
        n = ra["steps"][i]
        if n < STEPS:
            assert np.all(x[i, n:] == x[i, n - 1])
    assert np.all((ra["outcome"] >= 0) & (ra["outcome"] <= TIMEOUT))
    assert np.all(ra["steps"] <= STEPS)


def test_first_keys_do_not_depend_on_the_count():
    np.testing.assert_array_equal(np.asarray(case_keys(5, 3)), np.asarray(case_keys(5, 8))[:3])
    with pytest.raises(ValueError, match="episodes"):
        case_keys(5, 0)


def test_sums_match_a_python_step_loop(setup):
    env, params, policy = setup
    keys = case_keys(EVAL_SEED, 6)
    rec, _ = rollout(env, policy, params, keys)
    k_reset, k_init, k_run = jax.random.split(keys[1], 3)
    obs, state = env.reset(k_reset, params)
    ps = policy.init(k_init, obs, state, params)
    act = jax.jit(lambda k, ps, o, s: policy.act(k, ps, o, s, params))
    step = jax.jit(lambda k, s, a: env.step(k, s, a, params))
    ret = beh = 0.0
    egos = []
    for t in range(STEPS):
        k_act, k_step = jax.random.split(jax.random.fold_in(k_run, t))
        out, ps = act(k_act, ps, obs, state)
        obs, state, r, term, trunc, info = step(k_step, state, out.action)
        egos.append(comfort_sample(state.ego))
        ret += float(r)
        beh += float(hybrid_reward(info, out.option, params.reward)["behavior"])
        if bool(term | trunc):
            break
    assert int(rec.steps[1]) == t + 1
    assert float(rec.ret[1]) == pytest.approx(ret, rel=1e-4, abs=1e-3)
    assert float(rec.behavior_reward[1]) == pytest.approx(beh, rel=1e-4, abs=1e-3)
    # Comfort: the extremes of the states after each of the episode's steps.
    ext = episode_extremes(jnp.stack(egos), jnp.ones(len(egos), bool), params.dt)
    for name, want in ext._asdict().items():
        assert float(getattr(rec, name)[1]) == pytest.approx(float(want), rel=1e-4,
                                                             abs=1e-4), name


def test_comfort_counts_only_the_alive_steps(setup):
    """An episode that ends early: its comfort extremes are those of its own steps' states
    (the yaw rate from the trajectory's heading), not of the frozen steps after."""
    env, params, policy = setup
    params = default_params("left_turn", max_steps=STEPS, stuck_limit=1.5)  # stuck early
    rec, tr = rollout(env, policy, params, case_keys(EVAL_SEED, 6), trajectory=True, chunk=4)
    steps = np.asarray(rec.steps)
    assert np.any(steps < STEPS)
    heading = np.asarray(tr.heading)
    for i, n in enumerate(steps):
        samples = np.zeros((n, 3), np.float32)
        samples[:, 2] = heading[i, :n]
        want = episode_extremes(jnp.asarray(samples), jnp.ones(n, bool), params.dt)
        assert float(rec.max_abs_yaw_rate[i]) == pytest.approx(
            float(want.max_abs_yaw_rate), rel=1e-4, abs=1e-5)


def test_seed_streams_are_disjoint():
    assert len(set(RESERVED_SEEDS)) == len(RESERVED_SEEDS)
    assert all(train_seed(i) not in RESERVED_SEEDS for i in range(1000))
    assert train_seed(0) == TRAIN_SEED_OFFSET
    with pytest.raises(ValueError):
        train_seed(-1)
