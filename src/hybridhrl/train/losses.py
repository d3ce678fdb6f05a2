"""Double DQN targets and the Huber loss, rlax style (one transition; vmap over a batch).

Time-indexed names: `q_tm1` Q-values at the state where the action was taken, `a_tm1` that
action, `r_t` the reward that followed, `discount_t` the discount (gamma, times 0 on a true
termination, gamma**n for an n-step return), `q_t_value` the target network's Q-values at the
next state and `q_t_selector` the online network's Q-values there (paper eq. 3, in the usual
van Hasselt form: the online network selects, the target network evaluates).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def double_q_target(r_t, discount_t, q_t_value, q_t_selector):
    """Y = r_t + discount_t * q_t_value[argmax q_t_selector]; no gradient flows through it."""
    a_star = jnp.argmax(q_t_selector, axis=-1)
    bootstrap = jnp.take_along_axis(q_t_value, a_star[..., None], axis=-1)[..., 0]
    return jax.lax.stop_gradient(r_t + discount_t * bootstrap)


def double_q_learning(q_tm1, a_tm1, r_t, discount_t, q_t_value, q_t_selector):
    """TD error Y - q_tm1[a_tm1] of Double Q-learning, shape (...)."""
    target = double_q_target(r_t, discount_t, q_t_value, q_t_selector)
    q_a = jnp.take_along_axis(q_tm1, jnp.asarray(a_tm1)[..., None], axis=-1)[..., 0]
    return target - q_a


def huber_loss(x, delta: float = 1.0):
    """0.5 x^2 for |x| <= delta, else delta (|x| - 0.5 delta)."""
    ax = jnp.abs(x)
    quad = jnp.minimum(ax, delta)
    return 0.5 * quad**2 + delta * (ax - quad)


def n_step_return(rewards, discounts):
    """Discounted sum of rewards r_1..r_n with per-step discounts d_1..d_n (shape (n,)).

    G = r_1 + d_1 r_2 + d_1 d_2 r_3 + ...; the bootstrap discount is prod(d).
    Returns (G, prod(d)).
    """
    cum = jnp.concatenate([jnp.ones((1,), discounts.dtype), jnp.cumprod(discounts)[:-1]])
    return jnp.sum(cum * rewards), jnp.prod(discounts)


def large_margin_loss(q, a_demo, margin: float):
    """Supervised large-margin loss of DQfD (Hester et al. 2018), shape (...):
    max_a [q[a] + margin * (a != a_demo)] - q[a_demo], >= 0 and 0 once the demonstrated
    action leads every other by `margin`. `q` (..., A), `a_demo` int (...)."""
    a_demo = jnp.asarray(a_demo)
    others = margin * (jnp.arange(q.shape[-1]) != a_demo[..., None])
    q_demo = jnp.take_along_axis(q, a_demo[..., None], axis=-1)[..., 0]
    return jnp.max(q + others, axis=-1) - q_demo


def q_lambda_targets(r_t, discount_t, v_t, continues_t, lam: float):
    """Peng's Q(lambda) targets of one run of consecutive transitions t = 0..L-1, shape (L,):
    G_t = r_t + discount_t ((1 - lambda_t) v_t + lambda_t G_{t+1}), lambda_t = lambda while
    transition t+1 continues the run (`continues_t` 1, else 0: the run ends or was cut), and
    G_{L-1} = r + discount v. `v_t` is the bootstrap value at t's next state (Double DQN: the
    target network's value of the online network's greedy action). No gradient flows."""
    lam_t = lam * continues_t

    def back(g_next, x):
        r, d, v, lt = x
        g = r + d * ((1.0 - lt) * v + lt * g_next)
        return g, g

    _, g = jax.lax.scan(back, v_t[-1], (r_t, discount_t, v_t, lam_t), reverse=True)
    return jax.lax.stop_gradient(g)


def q_lambda_learning(q_tm1, a_tm1, r_t, discount_t, q_t_value, q_t_selector, valid, lam: float):
    """TD errors (R, L) of Double Q-learning with Peng's Q(lambda) targets on R runs of L
    consecutive transitions: Q-values (R, L, A), actions, rewards and discounts (R, L),
    `valid` (R, L) bool (a run's valid prefix: transition t+1 continues it while valid). The
    bootstrap value at each next state is the target network's value of the online
    network's greedy action, as in `double_q_target`."""
    a_star = jnp.argmax(q_t_selector, axis=-1)
    v = jnp.take_along_axis(q_t_value, a_star[..., None], axis=-1)[..., 0]
    continues = jnp.concatenate([valid[:, 1:], jnp.zeros_like(valid[:, :1])], axis=1)
    g = jax.vmap(q_lambda_targets, (0, 0, 0, 0, None))(r_t, discount_t, v,
                                                       continues.astype(v.dtype), lam)
    q_a = jnp.take_along_axis(q_tm1, jnp.asarray(a_tm1)[..., None], axis=-1)[..., 0]
    return g - q_a
