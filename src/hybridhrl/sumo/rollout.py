"""Evaluate any policy in SUMO traffic on our seeded test cases.

The host loop of one episode, every 0.1 s:

    SUMO state -> our EnvState (cars projected onto our routes) -> observation and events
    (`IntersectionEnv.observe`, `events.finish`: the same code as our world) -> policy (jitted
    once) -> our bicycle model steps the ego -> `SumoWorld.step` places it and advances SUMO.

Only the traffic comes from SUMO: the ego, its controllers, the observation, the events and
the records are ours. The key of test case i is split as in `hybridhrl.evaluate.rollout`
(reset, policy init, run; step t acts with `step_keys(run, t)[0]`), so the scene, the ego's
start and the policy's draws are those of our world's case i; step 0's env-step key, which
drives our world's traffic draws, seeds SUMO and its entries.

Forced brake: a car braking while it reacts to the ego, which is when SUMO has the ego as its
leader or as a foe on the junction ahead (`SumoWorld`), or when the ego intrudes into its
path ahead nearer than any other car (`hybridhrl.sim.traffic.ego_as_leader`, the test our
world's drivers use).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl._policy_step import policy_step
from hybridhrl.env import events
from hybridhrl.env.rewards import default_reward
from hybridhrl.env.state import EnvState
from hybridhrl.evaluate.comfort import comfort_sample
from hybridhrl.evaluate.harness import result_document
from hybridhrl.evaluate.policies import env_for
from hybridhrl.evaluate.rollout import (
    EpisodeRecord,
    as_dynamic,
    case_keys,
    case_split,
    record_step,
    start_record,
    step_keys,
    with_comfort,
)
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim import idm
from hybridhrl.sim.bicycle import step_bicycle
from hybridhrl.sim.drivers import EgoPose, constant_drivers, pose_history
from hybridhrl.sim.layout import project_to_route
from hybridhrl.sim.traffic import LATERAL_MARGIN, ego_as_leader, ego_induced_decel, leader_gaps
from hybridhrl.sim.vehicles import Vehicles
from hybridhrl.sumo import SumoError
from hybridhrl.sumo.world import CAR_COLUMNS, DEFAULT_SLOTS, SumoWorld


def unpack_cars(packed) -> dict:
    """`CarArrays.pack()` (N, len(CAR_COLUMNS)) as a dict of typed columns."""
    cols = {name: packed[:, i] for i, name in enumerate(CAR_COLUMNS)}
    cols["route"] = cols["route"].astype(jnp.int32)
    for flag in ("valid", "held", "sumo_reacts"):
        cols[flag] = cols[flag] > 0.5
    return cols


def sumo_vehicles(layout, params, cars, ego):
    """Our `Vehicles` (N,) and their poses from SUMO's cars (`unpack_cars`) and the ego.

    Each car's arc length is its centre projected onto its route; `ego_leader` marks the cars
    that react to the ego (see the module docstring).
    """
    n = cars["x"].shape[-1]
    s, _, _ = project_to_route(layout.routes, cars["route"], cars["x"], cars["y"])
    ones = jnp.ones(n, jnp.float32)
    zeros = jnp.zeros(n, bool)
    veh = Vehicles(
        route=cars["route"], s=s, speed=cars["speed"], accel=cars["accel"],
        desired_speed=cars["desired_speed"], length=ones * params.scene.vehicle_length,
        width=ones * params.scene.vehicle_width, valid=cars["valid"], held=cars["held"],
        recycle=zeros, entry_gap=ones * params.traffic.entry_gap_min,
        driver=constant_drivers(n, params.traffic.idm), ego_leader=zeros)
    pose = EgoPose(x=ego.x, y=ego.y, heading=ego.heading, speed=ego.speed)
    gap_e, _, _, _ = ego_as_leader(layout, veh, pose, params.ego.length, params.ego.width,
                                   jnp.full(n, -LATERAL_MARGIN), jnp.inf)
    gap_v, _ = leader_gaps(layout, veh)
    intrudes = (gap_e < idm.FREE_GAP) & (gap_e < gap_v)
    reacts = cars["valid"] & ~cars["held"] & (cars["sumo_reacts"] | intrudes)
    veh = eqx.tree_at(lambda v: v.ego_leader, veh, reacts)
    return veh, (cars["x"], cars["y"], cars["heading"])


@eqx.filter_jit
def sumo_step(env, policy, p, ego, packed, task, t, carry, k_run, first):
    """The jitted step of a SUMO episode (`env` and the policy's structure are static: one
    compile per policy structure, for any numeric `EnvParams` passed through `as_dynamic`;
    pass `t` and `first` as arrays).

    The events and record of reaching state `t` (the ego and SUMO's packed cars now; none on
    the `first` call, t = 0), then the policy's action and our bicycle model's next ego.
    Returns (ego next, carry, host) with `carry` = (policy state, option acting,
    EpisodeRecord, waiting time [s]) and `host` the (6,) vector the host loop reads: the next
    ego's x, y, heading, speed, whether the episode ended, the option chosen now.
    """
    pstate, option, rec, wait_time = carry
    cars = unpack_cars(packed)
    k_act, _ = step_keys(k_run, t)
    layout = layout_of(p)
    wait_time = jnp.where(first, 0.0,
                          wait_time + jnp.where(ego.speed < p.wait_speed, p.dt, 0.0))
    veh, poses = sumo_vehicles(layout, p, cars, ego)
    st = EnvState(ego=ego, vehicles=veh, task=task, step=t, wait_time=wait_time,
                  ego_history=pose_history(ego, p.dt))
    obs, info = env.observe(layout, st, p, poses)
    info, term, trunc = events.finish(info, st, ego_induced_decel(veh), p)
    ended = (term | trunc) & ~first
    stepped = record_step(rec, info, default_reward(info, p.reward), option, ended, p)
    rec = jax.tree_util.tree_map(lambda a, b: jnp.where(first, a, b), rec, stepped)
    out, pstate = policy_step(policy, t, k_act, pstate, obs, st, p)
    ego_next = step_bicycle(ego, out.action[0], out.action[1], p.ego, p.dt)
    host = jnp.stack([ego_next.x, ego_next.y, ego_next.heading, ego_next.speed,
                      ended.astype(jnp.float32), out.option.astype(jnp.float32)])
    return ego_next, (pstate, out.option, rec, wait_time), host


@eqx.filter_jit
def sumo_init(env, policy, p, ego, packed, task, k_init):
    """The carry (`sumo_step`) at the start of a SUMO episode."""
    cars = unpack_cars(packed)
    layout = layout_of(p)
    veh, poses = sumo_vehicles(layout, p, cars, ego)
    st = EnvState(ego=ego, vehicles=veh, task=task, step=jnp.int32(0),
                  wait_time=jnp.float32(0.0), ego_history=pose_history(ego, p.dt))
    obs, _ = env.observe(layout, st, p, poses)
    return (policy.init(k_init, obs, st, p), jnp.int32(-1), start_record(task),
            jnp.float32(0.0))


@dataclass
class EpisodeTrace:
    """What one SUMO episode looked like, per step t = 0..T (for rendering and checks)."""

    ego: np.ndarray  # (T + 1, 4) x, y, heading, speed
    sumo_ego: np.ndarray  # (T + 1, 3) x, y, heading of the ego as SUMO has it
    option: np.ndarray  # (T + 1,) option chosen at t (-1 after the end)
    cars: list  # per step: (M, 4) x, y, heading, speed of the valid cars
    collisions: int  # collisions SUMO itself reported
    teleports: int  # vehicles SUMO teleported (none expected: teleporting is off)
    overflow: int  # most cars left out of the slots in one step


def _ego_row(ego) -> np.ndarray:
    return np.array([float(ego.x), float(ego.y), float(ego.heading), float(ego.speed)])


def run_episode(world: SumoWorld, env, policy, params, case, *, trace: bool = False):
    """One SUMO episode of a test case (`case_inputs`): (EpisodeRecord of one episode,
    EpisodeTrace or None, SUMO's counts (collisions, teleports, overflow))."""
    dyn = as_dynamic(params)
    (ego, veh, task), k_init, k_run, seed = case
    world.reset(ego, veh, task, int(seed))
    cars = world.cars(ego)
    carry = sumo_init(env, policy, dyn, ego, cars.pack(), task, k_init)
    pose = _ego_row(ego)
    rows, opts, car_rows, sumo_rows, egos = [], [], [], [], []
    overflow, collisions, teleports = cars.overflow, 0, 0
    for t in range(int(params.max_steps) + 1):
        if t > 0:
            world.step(pose)
            collisions += len(world.collisions())
            teleports += world.lib.simulation.getStartingTeleportNumber()
            cars = world.cars(pose)
            overflow = max(overflow, cars.overflow)
        ego_next, carry, host = sumo_step(env, policy, dyn, ego, cars.pack(), task,
                                          np.int32(t), carry, k_run, np.bool_(t == 0))
        host = np.asarray(host)
        if t > 0:
            egos.append(ego)  # the state reached by step t, t = 1..n
        if trace:
            rows.append(pose)
            sumo_rows.append(np.asarray(cars.ego))
            opts.append(int(host[5]))
            car_rows.append(cars.rows())
        if host[4] > 0.5:
            break
        ego, pose = ego_next, host[:4]
    tr = None
    if trace:
        tr = EpisodeTrace(ego=np.stack(rows), sumo_ego=np.stack(sumo_rows),
                          option=np.asarray(opts), cars=car_rows,
                          collisions=collisions, teleports=teleports, overflow=overflow)
    return _comfort(carry[2], egos, params), tr, (collisions, teleports, overflow)


_with_comfort = eqx.filter_jit(with_comfort)


def _comfort(rec, egos, params):
    """`rec` with the comfort extremes of the ego states `egos` (n of them, one per step),
    padded to `max_steps` samples: one compile for every episode length."""
    n, size = len(egos), int(params.max_steps)
    samples = np.zeros((size, 3), np.float32)
    if n:
        stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *egos)
        samples[:n] = np.asarray(comfort_sample(stacked))
    alive = np.arange(size) < n
    return _with_comfort(rec, samples, alive, jnp.float32(params.dt))


@eqx.filter_jit
def _case(env, key, params):
    k_reset, k_init, k_run = case_split(key)
    _, k_step0 = step_keys(k_run, 0)
    seed = jax.random.bits(k_step0, (), jnp.uint32) % jnp.uint32(2**31 - 1)
    return env.reset(k_reset, params)[1], k_init, k_run, seed


def case_inputs(env, params, key):
    """What test case `key` (2,) needs, as numpy: our initial scene (ego, vehicles, task),
    the policy-init and run keys, and SUMO's seed (from step 0's env-step key, which drives
    our world's traffic draws). One compile per env, for any number of cases."""
    state, k_init, k_run, seed = _case(env, key, as_dynamic(params))
    scenes = (state.ego, state.vehicles, state.task)
    return jax.tree_util.tree_map(np.asarray, (scenes, k_init, k_run, seed))


def stack_records(recs: list[EpisodeRecord]) -> EpisodeRecord:
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *recs)


def evaluate_sumo(scenario: str, policy, *, policy_name: str | None = None,
                  episodes: int = NUM_TEST_CASES, seed: int = EVAL_SEED, params=None,
                  model: str = "krauss", slots: int = DEFAULT_SLOTS, progress=None,
                  trace_cases=(), cases=None) -> dict:
    """Roll `policy` out in SUMO traffic on `episodes` test cases of `seed` (or on the case
    indices `cases`, e.g. one failure to trace again): the result document of
    `hybridhrl.evaluate.harness.evaluate_policy`, plus `backend`, `sumo_model` and SUMO's own
    counts (`sumo`); with `trace_cases`, the `EpisodeTrace`s of those case indices under the
    key `traces` (not JSON; pop it before writing)."""
    from hybridhrl.env.params import default_params

    if getattr(policy, "samples_world", False):
        raise SumoError(f"policy {getattr(policy, 'name', type(policy).__name__)!r} samples "
                        "futures of the JAX world, which SUMO's traffic cannot give; evaluate "
                        "it with --backend jax")
    name = canonical_name(scenario)
    env = env_for(name, policy)
    params = default_params(name) if params is None else params
    indices = list(range(episodes)) if cases is None else [int(i) for i in cases]
    if not indices or min(indices) < 0:
        raise ValueError(f"evaluate_sumo: cases = {cases!r} must be non-negative case indices")
    keys = case_keys(seed, max(indices) + 1)
    recs, traces = [], {}
    totals = {"collisions_reported": 0, "teleports": 0, "max_overflow": 0}
    t0 = time.perf_counter()
    with SumoWorld(params, model=model, slots=slots, scenario=name) as world:
        for i in indices:
            rec, tr, (col, tele, over) = run_episode(
                world, env, policy, params, case_inputs(env, params, keys[i]),
                trace=i in trace_cases)
            recs.append(rec)
            totals["collisions_reported"] += col
            totals["teleports"] += tele
            totals["max_overflow"] = max(totals["max_overflow"], over)
            if tr is not None:
                traces[i] = tr
            if progress is not None:
                progress(1)
    wall = time.perf_counter() - t0
    doc = result_document(name, policy_name or getattr(policy, "name", type(policy).__name__),
                          len(indices), seed, stack_records(recs), params, wall)
    doc["backend"] = "sumo"
    doc["sumo_model"] = model
    doc["sumo"] = totals
    if trace_cases:
        doc["traces"] = traces
    return doc
