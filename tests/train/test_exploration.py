"""Adjusted heuristic exploration schedule against scripted return sequences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest

from hybridhrl.train import exploration as ex

K = 2  # period length: ring of 4k = 8 returns


def run(returns, eta=0.5, eps_min=0.1, done=None):
    state = ex.init_explore(K)
    eps = []
    for r in returns:
        state = ex.record_episode(state, jnp.float32(r), eta, eps_min)
        eps.append(float(state.epsilon))
    return state, eps


def test_period_alternation():
    flags = [bool(ex.in_exploration_period(e, K)) for e in range(9)]
    assert flags == [True, True, False, False, True, True, False, False, True]


def test_epsilon_waits_for_4k_episodes_then_goes_down_when_improving():
    state, eps = run([0, 0, 0, 0, 1, 1, 1, 1])  # latest 2k = 1+1+1+1 = 4 > 0
    assert eps[:7] == [1.0] * 7
    assert eps[7] == pytest.approx(0.5)
    _, eps = run([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2])
    # after ep 9: latest 2k (1, 1, 1, 2) = 5 beats the 2k before (0, 0, 0, 1) = 1
    assert eps[8] == pytest.approx(0.25)
    assert eps[9] == pytest.approx(0.125)
    assert eps[10] == pytest.approx(0.1)  # clipped at eps_min


def test_epsilon_goes_up_when_worse_and_clips_at_one():
    _, eps = run([0, 0, 0, 0, 1, 1, 1, 1, -5, -5, -5, -5, -5])
    assert eps[7] == pytest.approx(0.5)
    # ep 9: recent (1,1,1,-5) = -2 < prev (0,0,0,1) = 1 -> up
    assert eps[8] == pytest.approx(1.0)
    assert eps[9] == pytest.approx(1.0)  # clipped at 1
    # equal sums count as "not better": epsilon goes up (here stays clipped)
    _, eps = run([1] * 10)
    assert eps[-1] == 1.0


def test_ring_holds_the_latest_returns():
    state, _ = run(list(range(11)))
    assert int(state.episodes) == 11
    recent, previous = ex.window_sums(state)
    assert float(recent) == 10 + 9 + 8 + 7
    assert float(previous) == 6 + 5 + 4 + 3


def test_record_episodes_batch_equals_sequential():
    returns = jnp.array([3.0, -1.0, 2.0, 7.0])
    done = jnp.array([True, False, True, True])
    s0 = ex.init_explore(K)
    s_seq = s0
    for r, d in zip(returns.tolist(), done.tolist(), strict=True):
        if d:
            s_seq = ex.record_episode(s_seq, jnp.float32(r), 0.5, 0.1)
    s_bat = jax.jit(ex.record_episodes, static_argnums=(3, 4))(s0, returns, done, 0.5, 0.1)
    assert int(s_bat.episodes) == 3
    assert jnp.array_equal(s_bat.ring, s_seq.ring)
    assert s_bat.ring[:3].tolist() == [3.0, 2.0, 7.0]


def test_heuristic_mix_readings():
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    box = jax.vmap(lambda k: ex.heuristic_mix(k, True, 0.3, "paper_box"))(keys)
    assert bool(jnp.all(box[0]))  # paper_box: the rule always acts in exploration periods
    assert float(box[1].mean()) == pytest.approx(0.3, abs=0.03)  # noise with prob epsilon
    text = jax.vmap(lambda k: ex.heuristic_mix(k, True, 0.3, "paper_text"))(keys)
    assert float(text[0].mean()) == pytest.approx(0.3, abs=0.03)  # rule with prob epsilon
    greedy = jax.vmap(lambda k: ex.heuristic_mix(k, False, 0.3, "paper_box"))(keys)
    assert not bool(jnp.any(greedy[0])) and not bool(jnp.any(greedy[1]))


def test_linear_epsilon_and_epsilon_greedy():
    assert float(ex.linear_epsilon(0, 1.0, 0.1, 100)) == pytest.approx(1.0)
    assert float(ex.linear_epsilon(50, 1.0, 0.1, 100)) == pytest.approx(0.55)
    assert float(ex.linear_epsilon(500, 1.0, 0.1, 100)) == pytest.approx(0.1)
    keys = jax.random.split(jax.random.PRNGKey(1), 2000)
    a = jax.vmap(lambda k: ex.epsilon_greedy(k, 3, 5, 0.0))(keys)
    assert bool(jnp.all(a == 3))
    a = jax.vmap(lambda k: ex.epsilon_greedy(k, 3, 5, 1.0))(keys)
    assert set(a.tolist()) == {0, 1, 2, 3, 4}


def test_perturb_thresholds_keeps_structure():
    from hybridhrl.agents.rule import RuleThresholds

    th = RuleThresholds()
    p = ex.perturb_thresholds(jax.random.PRNGKey(0), th, 0.3)
    assert type(p) is RuleThresholds
    assert float(p.lt_time_gap) > 0 and float(p.lt_time_gap) != th.lt_time_gap
    same = ex.perturb_thresholds(jax.random.PRNGKey(0), th, 0.0)
    assert float(same.gs_gap_ahead) == pytest.approx(th.gs_gap_ahead)
