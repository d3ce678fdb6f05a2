"""Greedy rollouts of a policy on fixed held-out cases (the periodic test_X evaluation).

`rollout_cases(env, params, policy, keys)` runs one episode per key without exploration and
returns per-case arrays: outcome flags, per-layer reward sums (hybrid reward under the
policy's options), the env's scalar return and the number of steps. Pure; jit/vmap-able.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hybridhrl.train.hybrid_reward import hybrid_reward, trajectory_reward

OUTCOMES = ("success", "collision", "off_road", "timeout")


def rollout_one(env, params, policy, key):
    """One greedy episode (at most params.max_steps steps). Returns a dict of scalars."""
    k_reset, k_init, k_run = jax.random.split(key, 3)
    obs, state = env.reset(k_reset, params)
    pstate = policy.init(k_init, obs, state, params)
    zero = jnp.float32(0.0)
    carry0 = {"obs": obs, "state": state, "pstate": pstate, "done": jnp.bool_(False),
              "ret": zero, "r_behavior": zero, "r_throttle": zero, "r_steering": zero,
              "r_trajectory": zero, "steps": jnp.int32(0),
              **{k: jnp.bool_(False) for k in OUTCOMES}}

    def body(c, k):
        k_act, k_step = jax.random.split(k)
        out, pstate = policy.act(k_act, c["pstate"], c["obs"], c["state"], params)
        obs, state, r, term, trunc, info = env.step(k_step, c["state"], out.action, params)
        live = ~c["done"]
        hr = hybrid_reward(info, out.option, params.reward)
        rp = trajectory_reward(info, out.option, params.reward)
        add = lambda old, x: old + jnp.where(live, x, 0.0)  # noqa: E731
        new = {
            "obs": obs, "state": state, "pstate": pstate, "done": c["done"] | term | trunc,
            "ret": add(c["ret"], r), "r_behavior": add(c["r_behavior"], hr["behavior"]),
            "r_throttle": add(c["r_throttle"], hr["throttle"]),
            "r_steering": add(c["r_steering"], hr["steering"]),
            "r_trajectory": add(c["r_trajectory"], rp),
            "steps": c["steps"] + live.astype(jnp.int32),
            **{o: c[o] | (live & info[o]) for o in OUTCOMES},
        }
        # Freeze the finished episode (no further dynamics matter for the metrics).
        new["obs"] = jnp.where(c["done"], c["obs"], new["obs"])
        return new, None

    steps = int(params.max_steps) + 1
    final, _ = jax.lax.scan(body, carry0, jax.random.split(k_run, steps))
    return {k: final[k] for k in ("ret", "r_behavior", "r_throttle", "r_steering",
                                  "r_trajectory", "steps", *OUTCOMES)}


def rollout_cases(env, params, policy, keys):
    """`rollout_one` for every key (n, 2); dict of (n,) arrays."""
    return jax.vmap(lambda k: rollout_one(env, params, policy, k))(keys)


def summarize(results) -> dict:
    """Means over cases (rates for outcomes), as Python floats."""
    return {k: float(jnp.mean(jnp.asarray(v, jnp.float32))) for k, v in results.items()}
