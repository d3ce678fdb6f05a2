"""Adjusted heuristic exploration (paper Algorithms 1-2) and plain epsilon-greedy.

Schedule. Episodes are grouped into periods of k episodes (`period_episodes`) that alternate:
even periods explore with the rule policy, odd periods act greedily with the networks
(Algorithm 2: `(e / k) mod 2 == 0`). Epsilon starts at 1; after each finished episode, once
4k episodes are known, it is multiplied by eta when the return summed over the latest 2k
episodes beats the sum over the 2k before them, divided by eta otherwise, and clipped to
[eps_min, 1] (Algorithm 1).

Two readings of epsilon inside an exploration period (both offered, see ExplorationConfig):
  paper_box   the action always comes from the rule; with probability epsilon it is noised
              (Algorithm 2 as printed).
  paper_text  with probability epsilon the (noised) rule acts, otherwise the greedy network
              (the prose: epsilon is the probability of following the rule).
Noise: options by drawing the rule's thresholds with a log-normal factor; continuous controls
by adding Gaussian noise and snapping to the nearest bin; three-layer waypoints by adding
Gaussian noise to the rule's waypoint and snapping to the nearest candidate.

Adaptation to B parallel environments. Episodes finish out of step, several per iteration
or none. We keep one global episode counter e and a ring of the latest 4k completed
returns per seed. In each iteration the episodes that finished are recorded one at a time in
env-index order (a `lax.scan` over B): ring[e mod 4k] = R, e += 1, then the epsilon rule
above. A new episode's mode (explore or greedy) is fixed at its start from the period of the
global counter after that iteration's recordings, and kept for the whole episode; so about
half of the episodes in flight explore, as in the single-env algorithm.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.spec import epsilon_greedy

__all__ = ["epsilon_greedy"]  # re-exported: the exploration schedule's companion


class ExploreState(eqx.Module):
    epsilon: jnp.ndarray  # float32 scalar
    episodes: jnp.ndarray  # int32, completed episodes so far (global count e)
    ring: jnp.ndarray  # (4k,) float32, latest completed returns; ring[i mod 4k] = R_i


def init_explore(period_episodes: int) -> ExploreState:
    return ExploreState(epsilon=jnp.float32(1.0), episodes=jnp.int32(0),
                        ring=jnp.zeros((4 * period_episodes,), jnp.float32))


def in_exploration_period(episodes, period_episodes: int):
    """True when episode number `episodes` falls in an exploration period ((e // k) even)."""
    return (episodes // period_episodes) % 2 == 0


def window_sums(state: ExploreState):
    """(sum of the latest 2k returns, sum of the 2k before them)."""
    n = state.ring.shape[0]
    age = (state.episodes - 1 - jnp.arange(n)) % n  # 0 = latest
    recent = jnp.sum(jnp.where(age < n // 2, state.ring, 0.0))
    return recent, jnp.sum(state.ring) - recent


def record_episode(state: ExploreState, ret, eta, eps_min, valid=True) -> ExploreState:
    """Record one finished episode's return and adapt epsilon (no-op where `valid` is False)."""
    n = state.ring.shape[0]
    ring = state.ring.at[state.episodes % n].set(ret)
    new = ExploreState(epsilon=state.epsilon, episodes=state.episodes + 1, ring=ring)
    recent, previous = window_sums(new)
    factor = jnp.where(recent > previous, eta, 1.0 / eta)
    eps = jnp.where(new.episodes >= n, jnp.clip(state.epsilon * factor, eps_min, 1.0),
                    state.epsilon)
    new = ExploreState(epsilon=eps.astype(jnp.float32), episodes=new.episodes, ring=new.ring)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(valid, a, b), new, state)


def record_episodes(state: ExploreState, returns, done, eta, eps_min) -> ExploreState:
    """Record the episodes finished in one iteration, in env order. returns, done: (B,)."""
    def body(s, x):
        r, d = x
        return record_episode(s, r, eta, eps_min, d), None

    state, _ = jax.lax.scan(body, state, (returns.astype(jnp.float32), done))
    return state


def heuristic_mix(key, explore, epsilon, reading: str):
    """Per-step choice in Algorithm 2. Returns (use_rule, add_noise), booleans.

    `explore` is the episode's period flag; outside exploration periods both are False.
    """
    coin = jax.random.uniform(key) < epsilon
    if reading == "paper_box":
        return explore, explore & coin
    if reading == "paper_text":
        use = explore & coin
        return use, use
    raise ValueError(f"ExplorationConfig.reading = {reading!r}; choose paper_box or paper_text")


def perturb_thresholds(key, thresholds, sigma):
    """Every float leaf of the rule's thresholds times exp(sigma * N(0, 1)) (keeps signs)."""
    leaves, treedef = jax.tree_util.tree_flatten(thresholds)
    keys = jax.random.split(key, max(len(leaves), 1))
    new = [jnp.asarray(x, jnp.float32) * jnp.exp(sigma * jax.random.normal(k, jnp.shape(x)))
           for x, k in zip(leaves, keys, strict=False)]
    return jax.tree_util.tree_unflatten(treedef, new)


def linear_epsilon(step, start, end, decay_steps):
    """Epsilon-greedy schedule: linear from `start` to `end` over `decay_steps`, then flat."""
    frac = jnp.clip(step / decay_steps, 0.0, 1.0)
    return start + frac * (end - start)
