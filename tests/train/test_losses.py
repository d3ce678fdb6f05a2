"""Double DQN target and Huber loss against hand-computed values."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.train.losses import (
    double_q_learning,
    double_q_target,
    huber_loss,
    n_step_return,
    q_lambda_learning,
    q_lambda_targets,
)


def test_double_q_target_selects_online_evaluates_target():
    q_t_selector = jnp.array([1.0, 5.0, 2.0])  # online argmax: action 1
    q_t_value = jnp.array([10.0, 3.0, 20.0])  # target evaluates action 1 -> 3
    y = double_q_target(jnp.float32(1.0), jnp.float32(0.9), q_t_value, q_t_selector)
    assert float(y) == pytest.approx(1.0 + 0.9 * 3.0)


def test_double_q_learning_td_error_batch():
    q_tm1 = jnp.array([[1.0, 2.0], [0.5, -1.0]])
    a_tm1 = jnp.array([1, 0])
    r_t = jnp.array([0.5, -2.0])
    discount_t = jnp.array([0.99, 0.0])  # second transition terminated
    q_t_value = jnp.array([[4.0, 8.0], [100.0, 100.0]])
    q_t_selector = jnp.array([[0.0, 1.0], [1.0, 0.0]])
    td = double_q_learning(q_tm1, a_tm1, r_t, discount_t, q_t_value, q_t_selector)
    # (0.5 + 0.99 * 8) - 2 ; (-2 + 0) - 0.5
    assert jnp.allclose(td, jnp.array([0.5 + 0.99 * 8.0 - 2.0, -2.5]))


def test_no_gradient_through_target():
    import jax

    def f(qv):
        return double_q_learning(jnp.array([1.0, 2.0]), 0, 0.0, 0.9, qv, jnp.array([0.0, 1.0]))

    g = jax.grad(f)(jnp.array([3.0, 4.0]))
    assert jnp.all(g == 0.0)


def test_huber_loss_values():
    x = jnp.array([0.0, 0.5, -1.0, 3.0, -4.0])
    assert jnp.allclose(huber_loss(x, 1.0), jnp.array([0.0, 0.125, 0.5, 2.5, 3.5]))
    assert jnp.allclose(huber_loss(jnp.array([3.0]), 2.0), jnp.array([4.0]))  # 2*(3-1)


def test_n_step_return():
    g, d = n_step_return(jnp.array([1.0, 2.0, 3.0]), jnp.array([0.5, 0.5, 0.5]))
    assert float(g) == pytest.approx(1.0 + 0.5 * 2.0 + 0.25 * 3.0)
    assert float(d) == pytest.approx(0.125)


def test_large_margin_loss_against_hand_computed_values():
    from hybridhrl.train.losses import large_margin_loss

    q = jnp.array([[1.0, 2.0, 0.5], [3.0, 0.0, 0.0], [1.0, 1.5, 0.0]])
    a = jnp.array([0, 0, 1])
    # Row 0: max(1, 2 + .8, .5 + .8) - 1 = 1.8. Row 1: the demo leads by > margin -> 0.
    # Row 2: max(1 + .8, 1.5, .8) - 1.5 = 0.3 (leads, but by less than the margin).
    np.testing.assert_allclose(large_margin_loss(q, a, 0.8), [1.8, 0.0, 0.3], atol=1e-6)



def test_q_lambda_targets_against_hand_computed_values():
    r = jnp.array([1.0, 2.0, 3.0])
    d = jnp.array([0.9, 0.9, 0.9])
    v = jnp.array([10.0, 20.0, 30.0])  # bootstrap values at each next state
    cont = jnp.array([1.0, 1.0, 0.0])  # the run's last transition has no successor
    g2 = 3 + 0.9 * 30  # 30.0
    g1 = 2 + 0.9 * (0.5 * 20 + 0.5 * g2)  # 24.5
    g0 = 1 + 0.9 * (0.5 * 10 + 0.5 * g1)  # 16.525
    assert q_lambda_targets(r, d, v, cont, 0.5).tolist() == pytest.approx([g0, g1, g2])
    # lambda 0: every target is one-step; lambda 1: the discounted return to the run's end.
    assert q_lambda_targets(r, d, v, cont, 0.0).tolist() == pytest.approx([10.0, 20.0, 30.0])
    assert q_lambda_targets(r, d, v, cont, 1.0)[0] == pytest.approx(
        1 + 0.9 * (2 + 0.9 * (3 + 0.9 * 30)))


def test_q_lambda_targets_stop_at_a_cut_and_a_termination():
    r, v = jnp.array([1.0, 2.0, 3.0]), jnp.array([10.0, 20.0, 30.0])
    # A cut after t = 0 (truncation: the next entry is another episode's): t = 0 bootstraps.
    cut = q_lambda_targets(r, jnp.full(3, 0.9), v, jnp.array([0.0, 1.0, 0.0]), 0.9)
    assert float(cut[0]) == pytest.approx(1 + 0.9 * 10)
    # A termination at t = 1 (discount 0): nothing after it reaches t = 0.
    term = q_lambda_targets(r, jnp.array([0.9, 0.0, 0.9]), v, jnp.array([1.0, 1.0, 0.0]), 1.0)
    assert term.tolist() == pytest.approx([1 + 0.9 * 2, 2.0, 3 + 0.9 * 30])


def test_q_lambda_learning_with_lambda_0_is_double_q_learning_per_transition():
    k = jax.random.split(jax.random.PRNGKey(0), 5)
    q, q_val, q_sel = (jax.random.normal(kk, (3, 4, 2)) for kk in k[:3])
    a = jax.random.randint(k[3], (3, 4), 0, 2)
    r = jax.random.normal(k[4], (3, 4))
    d = jnp.full((3, 4), 0.9).at[1, 2].set(0.0)
    valid = jnp.ones((3, 4), bool).at[2, 3].set(False)
    one_step = double_q_learning(q, a, r, d, q_val, q_sel)
    assert jnp.allclose(q_lambda_learning(q, a, r, d, q_val, q_sel, valid, 0.0), one_step)
    # lambda 1 on a run of two: the first target sums both rewards, then bootstraps.
    run = q_lambda_learning(q[:1, :2], a[:1, :2], r[:1, :2], d[:1, :2], q_val[:1, :2],
                            q_sel[:1, :2], jnp.ones((1, 2), bool), 1.0)
    v1 = q_val[0, 1, jnp.argmax(q_sel[0, 1])]
    expect = r[0, 0] + 0.9 * (r[0, 1] + 0.9 * v1) - q[0, 0, a[0, 0]]
    assert float(run[0, 0]) == pytest.approx(float(expect), rel=1e-5)


def test_a_committed_go_bootstraps_on_go_whatever_wait_is_worth():
    """Under `commit` the Double DQN target after GO selects GO at s' (the mask), and is
    evaluated by the target network there: Y = r + d Q'(s', GO), by hand."""
    from hybridhrl.agents.spec import AgentSpec, mask_options

    spec = AgentSpec("hybrid2", "left_turn", obs_size=24, commit=True)
    selector = jnp.array([[9.0, 1.0], [9.0, 1.0]])  # online Q at s': WAIT looks better
    value = jnp.array([[4.0, 2.0], [4.0, 2.0]])  # target network's Q at s'
    option = jnp.array([0, 1])  # WAIT, then GO taken at s
    y = double_q_target(jnp.array([0.5, 0.5]), jnp.array([0.9, 0.9]), value,
                        mask_options(spec, selector, option))
    np.testing.assert_allclose(y, [0.5 + 0.9 * 4.0, 0.5 + 0.9 * 2.0])
