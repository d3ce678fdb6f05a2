"""Batched evaluation rollouts of any `Policy` (learned or rule) over fixed test cases.

No auto-reset: every episode runs `max_steps` steps under `lax.scan`, and once it ends (a
terminal event or truncation) its state and its record are frozen by a done mask. The scan
runs over the vmapped step of all episodes; one compiled call evaluates the whole batch.

After the scan, the same compiled program filters the ego's per-step signals and records
each episode's comfort extremes (`hybridhrl.evaluate.comfort`, nuPlan's `ego_is_comfortable`)
over its alive steps.

Per-episode key use: `key -> (reset, policy init, run)`, and step t of the run uses
`fold_in(run, t) -> (act, env step)`; so episode i of a seed is the same scene for every policy.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl._policy_step import policy_step
from hybridhrl.env.observation import TTC_MAX
from hybridhrl.env.rewards import (
    COLLISION,
    OFF_ROAD,
    OUTCOMES,
    SUCCESS,
    TIMEOUT,
    hybrid_reward,
)
from hybridhrl.evaluate.comfort import Extremes, comfort_sample, episode_extremes
from hybridhrl.evaluate.exported import cached_program
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES

__all__ = ["COLLISION", "OFF_ROAD", "OUTCOMES", "SUCCESS", "TIMEOUT", "EpisodeRecord",
           "Trajectory", "as_dynamic", "case_keys", "case_split", "episode_batch", "record_step",
           "probe_rollout", "rollout", "start_record", "step_keys", "with_comfort"]


class EpisodeRecord(eqx.Module):
    """What one episode produced; every field has the batch shape (E,)."""

    outcome: jnp.ndarray  # int32 index into OUTCOMES
    steps: jnp.ndarray  # int32 steps until the episode ended
    ret: jnp.ndarray  # sum of the env's scalar reward
    behavior_reward: jnp.ndarray  # sums of the hybrid per-layer rewards (active option)
    throttle_reward: jnp.ndarray
    steering_reward: jnp.ndarray
    min_ttc: jnp.ndarray  # smallest time-to-collision with any car seen [s] (capped)
    jerk_sum: jnp.ndarray  # sum over steps of |(jerk_long, jerk_lat)| [m/s^3]
    proactive_steps: jnp.ndarray  # int32 steps with option 1 (GO / LANE_CHANGE)
    forced_brake: jnp.ndarray  # bool, some car reacting to the ego braked harder than allowed
    max_induced_decel: jnp.ndarray  # hardest braking of a car reacting to the ego [m/s^2]
    start_lane: jnp.ndarray  # int32 task facts, for breakdowns
    blocked_lane: jnp.ndarray
    # Comfort: extremes over the episode's steps of the filtered signals (evaluate.comfort);
    # set by `with_comfort` once the episode is over (0 before).
    min_lon_accel: jnp.ndarray  # most negative longitudinal acceleration [m/s^2]
    max_lon_accel: jnp.ndarray  # [m/s^2]
    max_abs_lat_accel: jnp.ndarray  # [m/s^2]
    max_abs_yaw_rate: jnp.ndarray  # [rad/s]
    max_abs_yaw_accel: jnp.ndarray  # [rad/s^2]
    max_abs_lon_jerk: jnp.ndarray  # [m/s^3]
    max_abs_jerk: jnp.ndarray  # jerk of the acceleration's magnitude [m/s^3]


class Trajectory(eqx.Module):
    """Per-step ego trace, each (E, T); frozen after the end (see `alive`)."""

    x: jnp.ndarray
    y: jnp.ndarray
    heading: jnp.ndarray
    speed: jnp.ndarray
    option: jnp.ndarray
    waypoint: jnp.ndarray
    alive: jnp.ndarray  # bool: the step belongs to the episode


def case_keys(seed: int = EVAL_SEED, episodes: int = NUM_TEST_CASES):
    """The per-episode keys (episodes, 2) of a seed; the first n keys do not depend on n."""
    if episodes < 1:
        raise ValueError(f"episodes = {episodes!r} must be >= 1")
    root = jax.random.PRNGKey(int(seed))
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(episodes))


def case_split(key):
    """An episode's key -> (reset, policy init, run) keys."""
    return jax.random.split(key, 3)


def step_keys(k_run, t):
    """(act, env step) keys of step `t` of a run."""
    return jax.random.split(jax.random.fold_in(k_run, t))


def _freeze(done, old, new):
    return jax.tree_util.tree_map(lambda o, n: jnp.where(done, o, n), old, new)


def _outcome(info):
    return jnp.where(info.collision, COLLISION, jnp.where(
        info.off_road, OFF_ROAD, jnp.where(info.success, SUCCESS, TIMEOUT))).astype(jnp.int32)


def start_record(task) -> EpisodeRecord:
    """The record of an episode before its first step (`task`: the scene's `Task`)."""
    f0 = jnp.float32(0.0)
    return EpisodeRecord(
        outcome=jnp.int32(TIMEOUT), steps=jnp.int32(0), ret=f0, behavior_reward=f0,
        throttle_reward=f0, steering_reward=f0, min_ttc=jnp.float32(TTC_MAX), jerk_sum=f0,
        proactive_steps=jnp.int32(0), forced_brake=jnp.bool_(False), max_induced_decel=f0,
        start_lane=task.start_lane,
        blocked_lane=task.blocked_lane,
        **{name: f0 for name in Extremes._fields},
    )


def record_step(rec: EpisodeRecord, info, reward, option, ended, params) -> EpisodeRecord:
    """`rec` after one more step: its `StepInfo`, scalar reward, the option that was active
    (its hybrid rewards) and whether the episode ended with it."""
    hr = hybrid_reward(info, option, params.reward)
    return EpisodeRecord(
        outcome=jnp.where(ended, _outcome(info), rec.outcome),
        steps=rec.steps + 1,
        ret=rec.ret + reward,
        behavior_reward=rec.behavior_reward + hr["behavior"],
        throttle_reward=rec.throttle_reward + hr["throttle"],
        steering_reward=rec.steering_reward + hr["steering"],
        min_ttc=jnp.minimum(rec.min_ttc, info.min_ttc),
        jerk_sum=rec.jerk_sum + jnp.hypot(info.jerk_long, info.jerk_lat),
        proactive_steps=rec.proactive_steps + (option == 1).astype(jnp.int32),
        forced_brake=rec.forced_brake | info.forced_brake,
        max_induced_decel=jnp.maximum(rec.max_induced_decel, info.induced_decel),
        start_lane=rec.start_lane,
        blocked_lane=rec.blocked_lane,
        **{name: getattr(rec, name) for name in Extremes._fields},
    )


def with_comfort(rec: EpisodeRecord, samples, alive, dt) -> EpisodeRecord:
    """`rec` of a finished episode with its comfort extremes: `samples` (T, 3) the
    `comfort_sample` of the ego state after each step, `alive` (T,) bool whether the step
    belongs to the episode (a prefix), `dt` the step [s]."""
    ext = episode_extremes(samples, alive, dt)
    return dataclasses.replace(rec, **ext._asdict())


def _episodes(env, policy, params, num_steps: int, trajectory: bool, keys, probe=None):
    """(EpisodeRecord (E,), Trajectory (E, T) or None, (per-step probe output (E, T, ...),
    alive (E, T)) or None) of one episode per key (E, 2); `probe(state, output, new_state,
    info)` -> pytree, recorded at every step (`alive`: the episode had not ended before the
    step; later outputs mean nothing).

    The scan runs over a vmapped step (rather than a vmap over each episode's scan): the same
    numbers, and the step is traced once, not re-traced by the scan's batching rule (about
    half the tracing time of a rollout)."""
    k_reset, k_init, k_run = jnp.moveaxis(jax.vmap(case_split)(keys), 1, 0)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(k_reset, params)
    pstate = jax.vmap(policy.init, in_axes=(0, 0, 0, None))(k_init, obs, state, params)
    rec = jax.vmap(start_record)(state.task)

    def step(carry, t, k_run):
        obs, state, pstate, rec, done = carry
        k_act, k_step = step_keys(k_run, t)
        out, pstate_new = policy_step(policy, t, k_act, pstate, obs, state, params)
        obs_new, state_new, reward, term, trunc, info = env.step(k_step, state, out.action,
                                                                 params)
        ended = term | trunc
        rec_new = record_step(rec, info, reward, out.option, ended, params)
        carry_new = (obs_new, state_new, pstate_new, rec_new, done | ended)
        carry_out = _freeze(done, carry, carry_new)
        trace = None
        if trajectory:
            e = carry_out[1].ego
            trace = Trajectory(x=e.x, y=e.y, heading=e.heading, speed=e.speed,
                               option=jnp.where(done, -1, out.option),
                               waypoint=jnp.where(done, -1, out.waypoint), alive=~done)
        probed = None if probe is None else (probe(state, out, state_new, info), ~done)
        comfort = (comfort_sample(carry_out[1].ego), ~done)  # (3,), alive
        return carry_out, (trace, probed, comfort)

    def body(carry, t):
        return jax.vmap(step, in_axes=(0, None, 0))(carry, t, k_run)

    carry = (obs, state, pstate, rec, jnp.zeros(keys.shape[0], bool))
    (_, _, _, rec, _), per_step = jax.lax.scan(body, carry, jnp.arange(num_steps))
    trace, probed, (samples, alive) = jax.tree_util.tree_map(
        lambda a: jnp.swapaxes(a, 0, 1), per_step)  # (T, E, ...) -> (E, T, ...)
    rec = jax.vmap(with_comfort, in_axes=(0, 0, 0, None))(rec, samples, alive, params.dt)
    return rec, trace, probed


def episode_batch(env, policy, params, keys, num_steps: int) -> EpisodeRecord:
    """The records (E,) of one greedy episode per key (E, 2) of at most `num_steps` steps;
    pure (jit and vmap it as needed: training's validation vmaps it over seeds)."""
    return _episodes(env, policy, params, num_steps, False, keys)[0]


@eqx.filter_jit
def _rollout_jit(env, policy, params, keys, num_steps, trajectory, probe=None):
    return _episodes(env, policy, params, num_steps, trajectory, keys, probe)


def _out_tree(trajectory: bool):
    """The structure of `_episodes`' result without a probe (known without tracing)."""
    like = lambda cls: cls(**{f.name: 0 for f in dataclasses.fields(cls)})  # noqa: E731
    return jax.tree_util.tree_structure(
        (like(EpisodeRecord), like(Trajectory) if trajectory else None, None))


def _program(env, policy, params, keys, num_steps: int, trajectory: bool, probe):
    """`run(keys) -> _episodes(...)` for key batches of the shape of `keys`: without a probe,
    the on-disk exported program where the compilation cache is on (`evaluate.exported`),
    else the jitted rollout."""
    cached = None if probe is not None else cached_program(
        "rollout", lambda tree, k: _episodes(*tree, num_steps, trajectory, k),
        (env, policy, params), (keys,), _out_tree(trajectory), (num_steps, trajectory))
    return cached or (lambda k: _rollout_jit(env, policy, params, k, num_steps, trajectory,
                                             probe))


def as_dynamic(tree):
    """Turn the Python-number leaves of an equinox pytree into arrays (one compile for all
    values: thresholds in a grid search, densities in a sweep)."""
    return jax.tree_util.tree_map(
        lambda v: jnp.asarray(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
        else v, tree)


def rollout(env, policy, params, keys, *, trajectory: bool = False, chunk: int | None = None,
            progress=None):
    """Run every episode of `keys` (E, 2) to its end under `policy`.

    Args:
      env: an `IntersectionEnv` (static).
      policy: any `agents.base.Policy`; array leaves stay traced (no recompile when they change).
      params: `EnvParams`; its `max_steps` (a concrete number) fixes the scan length.
      keys: per-episode keys, see `case_keys`.
      trajectory: also return the per-step ego `Trajectory` (E, T).
      chunk: evaluate at most this many episodes per compiled call (memory bound).
      progress: optional callable(n) told after each chunk how many episodes it finished.

    Returns:
      (EpisodeRecord with fields (E,), Trajectory or None).
    """
    rec, trace, _ = _chunked(env, policy, params, keys, trajectory, None, chunk, progress)
    return rec, trace


def probe_rollout(env, policy, params, keys, probe, *, chunk: int | None = None):
    """`rollout` that also records `probe(state, output, new_state, info)` (a pure function
    of one scene's step returning a pytree of arrays; module-level, so that it compiles once)
    at every step: returns (EpisodeRecord (E,), probe outputs (E, T, ...), alive (E, T):
    whether the episode was still running at the step; outputs where it is False mean
    nothing)."""
    rec, _, (probed, alive) = _chunked(env, policy, params, keys, False, probe, chunk, None)
    return rec, probed, alive


def _chunked(env, policy, params, keys, trajectory, probe, chunk, progress):
    """(records, trajectory or None, probe outputs or None) of `keys`, `chunk` at a time."""
    num_steps = int(params.max_steps)
    dyn_params = as_dynamic(params)
    keys = jnp.asarray(keys)
    n = keys.shape[0]
    chunk = n if chunk is None else max(1, int(chunk))
    run = _program(env, policy, dyn_params, keys[:chunk], num_steps, trajectory, probe)
    parts = []
    for start in range(0, n, chunk):
        part = keys[start:start + chunk]
        if part.shape[0] < chunk and n > chunk:  # pad the last chunk: one compiled shape
            pad = jnp.repeat(part[-1:], chunk - part.shape[0], axis=0)
            out = run(jnp.concatenate([part, pad]))
            out = jax.tree_util.tree_map(lambda a, m=part.shape[0]: a[:m], out)
        else:
            out = run(part)
        parts.append(out)
        if progress is not None:
            jax.block_until_ready(out[0])
            progress(int(part.shape[0]))
    cat = lambda *xs: jnp.concatenate(xs)  # noqa: E731
    rec = jax.tree_util.tree_map(cat, *[p[0] for p in parts])
    trace = None if not trajectory else jax.tree_util.tree_map(cat, *[p[1] for p in parts])
    probed = None if probe is None else jax.tree_util.tree_map(cat, *[p[2] for p in parts])
    return rec, trace, probed
