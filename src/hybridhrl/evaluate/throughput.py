"""Simulator throughput: env steps per second with random actions, after compilation.

One env step = 0.1 s of simulated time for one scene, observation and events included,
auto-reset on. Used by `hybridhrl bench`, `hybridhrl demo` and benchmarks/sim_throughput.py.
"""

from __future__ import annotations

import math
import os
import resource
import time

import jax

from hybridhrl.env import AutoReset, IntersectionEnv


def make_rollout(env, params, batch: int, steps: int):
    """A jitted function key -> scalar that runs `steps` batched random-action steps.

    The scalar (a sum of rewards and observations) keeps the work from being optimized away.
    """
    auto = AutoReset(env)
    v_reset = jax.vmap(auto.reset, in_axes=(0, None))

    def run(key):
        key_reset, key_run = jax.random.split(key)
        _, state = v_reset(jax.random.split(key_reset, batch), params)

        def body(carry, _):
            state, key, acc = carry
            key, key_act, key_env = jax.random.split(key, 3)
            action = jax.random.uniform(key_act, (batch, 2), minval=-1.0, maxval=1.0)
            # Same results as jax.vmap(auto.step); resets only the envs that ended.
            obs, state, reward, _, _, _ = auto.step_batch(
                jax.random.split(key_env, batch), state, action, params)
            return (state, key, acc + reward.sum() + obs.sum()), None

        (_, _, acc), _ = jax.lax.scan(body, (state, key_run, 0.0), None, length=steps)
        return acc

    return jax.jit(run)


def state_bytes_per_scene(env, params) -> int:
    """Bytes of one scene's `EnvState` (the memory a batch needs per scene, before the step's
    temporaries)."""
    _, state = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)
    return sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree_util.tree_leaves(state))


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far [MiB] (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(scenario: str, batch: int, steps: int, repeats: int = 3) -> dict:
    """Best-of-`repeats` throughput of `scenario` at `batch` scenes for `steps` steps.

    Returns a dict with scenario, batch, steps, steps_per_s (wall clock), cpu_ms_per_step
    (CPU time of this process per batched step, all threads, in the fastest run), seconds,
    compile_s, backend, state_bytes_per_scene, peak_rss_mib (the process so far)
    and load_avg (the 1-minute load average before the timed runs).
    """
    if batch < 1 or steps < 1 or repeats < 1:
        raise ValueError(f"measure: batch, steps and repeats must be >= 1; got {batch}, "
                         f"{steps}, {repeats}")
    env = IntersectionEnv(scenario)
    params = env.default_params
    run = make_rollout(env, params, batch, steps)
    t0 = time.perf_counter()
    jax.block_until_ready(run(jax.random.PRNGKey(0)))
    compile_s = time.perf_counter() - t0
    load = os.getloadavg()[0]
    best, cpu = float("inf"), float("inf")
    for r in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(run(jax.random.PRNGKey(r + 1)))
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return {
        "scenario": env.config.scenario,
        "batch": batch,
        "steps": steps,
        "steps_per_s": batch * steps / best,
        "cpu_ms_per_step": 1e3 * cpu / steps,
        "seconds": best,
        "compile_s": compile_s,
        "backend": jax.default_backend(),
        "state_bytes_per_scene": state_bytes_per_scene(env, params),
        "peak_rss_mib": peak_rss_mib(),
        "load_avg": load,
    }


def format_row(row: dict) -> str:
    """One table line for a `measure` result."""
    return (f"{row['scenario']:12s} batch {row['batch']:5d}: {row['steps_per_s']:14,.0f} "
            f"steps/s (compile {row['compile_s']:.1f} s)")
