"""The functional env: jit/vmap, determinism, events, auto-reset, long random rollouts."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl import AutoReset, IntersectionEnv, replace_params
from hybridhrl.env.events import StepInfo
from hybridhrl.scenarios import SCENARIO_NAMES
from hybridhrl.scenarios.base import layout_of
from hybridhrl.sim.bicycle import make_ego
from hybridhrl.sim.collision import boxes_overlap
from hybridhrl.sim.layout import on_drivable_surface
from hybridhrl.sim.vehicles import vehicle_poses

SCENARIOS = list(SCENARIO_NAMES)


@pytest.fixture(scope="module", params=SCENARIOS)
def env(request):
    return IntersectionEnv(request.param)


def rollout(env, params, key, actions):
    """Scan one episode-agnostic trajectory (AutoReset) from `key` with fixed actions."""
    auto = AutoReset(env)
    k_reset, k_run = jax.random.split(key)
    _, state = auto.reset(k_reset, params)

    def body(state, xs):
        k, a = xs
        obs, state, reward, term, trunc, info = auto.step(k, state, a, params)
        return state, (obs, reward, state.ego.x, state.vehicles.s)

    keys = jax.random.split(k_run, actions.shape[0])
    return jax.lax.scan(body, state, (keys, actions))[1]


# ---------------------------------------------------------------- shapes and info
def test_reset_and_step_shapes(env):
    params = env.default_params
    obs, state = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
    assert obs.shape == (env.observation_size,) and obs.dtype == jnp.float32
    out = jax.jit(env.step)(jax.random.PRNGKey(1), state, jnp.array([0.2, -0.1]), params)
    obs2, state2, reward, terminated, truncated, info = out
    assert obs2.shape == obs.shape and reward.shape == () and reward.dtype == jnp.float32
    assert terminated.dtype == jnp.bool_ and truncated.dtype == jnp.bool_
    assert isinstance(info, StepInfo) and info.final_obs is None
    assert float(info.speed) == float(state2.ego.speed)
    assert float(info.steer) == float(state2.ego.steer)
    assert int(state2.step) == 1
    # Every float leaf of the state is float32 (no float64 creeping in).
    for leaf in jax.tree_util.tree_leaves(state2):
        assert leaf.dtype in (jnp.float32, jnp.int32, jnp.bool_), leaf.dtype


# ---------------------------------------------------------------- jit, vmap, determinism
def test_jit_traces_once_for_repeated_calls():
    env = IntersectionEnv("left_turn")
    params = env.default_params
    traces = {"reset": 0, "step": 0}

    def reset(key, p):
        traces["reset"] += 1
        return env.reset(key, p)

    def step(key, s, a, p):
        traces["step"] += 1
        return env.step(key, s, a, p)

    j_reset, j_step = jax.jit(reset), jax.jit(step)
    _, state = j_reset(jax.random.PRNGKey(0), params)
    for i in range(5):
        _, state, *_ = j_step(jax.random.PRNGKey(i), state, jnp.array([0.5, 0.0]), params)
        _, _ = j_reset(jax.random.PRNGKey(i + 10), params)
    # New numeric params of the same structure do not retrace either.
    other = replace_params(params, density=10.0, dt=0.05)
    j_step(jax.random.PRNGKey(9), state, jnp.array([0.0, 0.0]), other)
    assert traces == {"reset": 1, "step": 1}


def test_same_key_same_trajectory_different_keys_differ(env):
    params = env.default_params
    actions = jax.random.uniform(jax.random.PRNGKey(5), (120, 2), minval=-1.0, maxval=1.0)
    run = jax.jit(lambda k: rollout(env, params, k, actions))
    a = run(jax.random.PRNGKey(1))
    b = run(jax.random.PRNGKey(1))
    c = run(jax.random.PRNGKey(2))
    for xa, xb in zip(a, b, strict=True):
        np.testing.assert_array_equal(xa, xb)
    assert not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[3], c[3])


def test_vmap_over_keys_matches_single_calls(env):
    params = env.default_params
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    # Compiled, as they are used (eager op-by-op dispatch of a step compiles ~800 programs).
    obs_b, state_b = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    actions = jnp.array([[1.0, 0.0], [-1.0, 0.5], [0.3, -1.0], [0.0, 0.0]])
    step_keys = jax.random.split(jax.random.PRNGKey(4), 4)
    out_b = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(step_keys, state_b, actions,
                                                                   params)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    for i in range(4):
        obs_i, state_i = reset(keys[i], params)
        np.testing.assert_allclose(obs_b[i], obs_i, rtol=1e-5, atol=1e-6)
        out_i = step(step_keys[i], state_i, actions[i], params)
        np.testing.assert_allclose(out_b[0][i], out_i[0], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(out_b[2][i], out_i[2], rtol=1e-5, atol=1e-5)


def stack_params(plist):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *plist)


def test_vmap_over_params(env):
    base = env.default_params
    densities = [0.0, 20.0, 60.0, 120.0]
    params = stack_params([replace_params(base, density=d) for d in densities])
    keys = jax.random.split(jax.random.PRNGKey(0), 256)

    def mean_valid(p):
        _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, p)
        flowing = state.vehicles.valid & ~state.vehicles.held  # go straight: not the blocker
        count = jnp.mean(jnp.sum(flowing, axis=-1))
        obs, state, reward, *_ = jax.vmap(env.step, in_axes=(0, 0, None, None))(
            keys, state, jnp.zeros(2), p)
        return count, reward

    counts, rewards = jax.jit(jax.vmap(mean_valid))(params)
    counts = np.asarray(counts)
    assert counts[0] == 0.0 and np.all(np.diff(counts) > 0.0), counts
    assert np.all(np.isfinite(np.asarray(rewards)))
    # Batched params give the same answer as one unbatched call.
    single, _ = jax.jit(mean_valid)(replace_params(base, density=60.0))
    np.testing.assert_allclose(counts[2], single)


# ---------------------------------------------------------------- events
def put_ego(state, x, y, heading, speed=0.0):
    return eqx.tree_at(lambda s: s.ego, state, make_ego(x, y, heading, speed))


def test_collision_event_when_the_ego_sits_on_a_car(env):
    params = env.default_params
    layout = layout_of(params)
    _, state = env.reset(jax.random.PRNGKey(11), params)
    veh = state.vehicles
    i = int(np.argmax(np.asarray(veh.valid)))
    assert bool(veh.valid[i])
    vx, vy, vh = vehicle_poses(layout, veh)
    # After one step the car moved by at most speed * dt; put the ego right on top of it.
    state = put_ego(state, vx[i], vy[i], vh[i], veh.speed[i])
    _, _, reward, terminated, truncated, info = env.step(
        jax.random.PRNGKey(0), state, jnp.array([0.0, 0.0]), params)
    assert bool(info.collision) and bool(terminated) and not bool(truncated)
    assert not bool(info.success) and not bool(info.timeout)
    assert float(reward) < -params.reward.collision_penalty + 1.0


def test_off_road_event(env):
    params = replace_params(env.default_params, density=0.0)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    state = put_ego(state, 12.0, -12.0, 0.0, 1.0)  # in the corner between two arms
    _, _, reward, terminated, _, info = env.step(jax.random.PRNGKey(0), state, jnp.zeros(2),
                                                 params)
    assert bool(info.off_road) and bool(terminated) and not bool(info.collision)


def test_success_event():
    for scenario, pose in [("left_turn", (-20.0, 1.75, np.pi)),
                           ("go_straight", (5.25, 20.0, np.pi / 2))]:
        env = IntersectionEnv(scenario)
        params = replace_params(env.default_params, density=0.0)
        _, state = env.reset(jax.random.PRNGKey(0), params)
        state = put_ego(state, *pose, 5.0)
        _, _, reward, terminated, _, info = env.step(jax.random.PRNGKey(0), state, jnp.zeros(2),
                                                     params)
        assert bool(info.success) and bool(terminated), scenario
        assert float(reward) > 0.0


def test_truncation_at_max_steps_and_stuck_timeout(env):
    params = replace_params(env.default_params, max_steps=5, density=0.0)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    for _ in range(5):
        _, state, _, terminated, truncated, info = env.step(
            jax.random.PRNGKey(0), state, jnp.array([0.1, 0.0]), params)
    assert bool(truncated) and not bool(terminated) and bool(info.timeout)
    params = replace_params(env.default_params, stuck_limit=0.3, density=0.0, ego_speed_max=0.0)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    flags = []
    for _ in range(5):
        _, state, _, terminated, truncated, info = env.step(
            jax.random.PRNGKey(0), state, jnp.array([-1.0, 0.0]), params)
        flags.append((bool(terminated), bool(info.stuck), bool(info.timeout)))
    assert (True, True, True) in flags and not bool(truncated)


@pytest.mark.parametrize("counts_as_collision", [False, True])
def test_forced_brake_is_a_collision_only_in_a_training_world_that_says_so(counts_as_collision):
    """`finish`: a car braking harder than hard_brake is a forced brake; with
    forced_brake_is_collision it also ends the episode as a collision (and voids a success in
    the same step), without it the episode goes on and the outcome is untouched."""
    from types import SimpleNamespace

    from hybridhrl.env.events import finish

    params = replace_params(IntersectionEnv("left_turn").default_params,
                            forced_brake_is_collision=counts_as_collision)
    f, t = jnp.bool_(False), jnp.bool_(True)
    z = jnp.float32(0.0)
    raw = StepInfo(collision=f, off_road=f, success=t, timeout=f, stuck=f, jerk_long=z,
                   jerk_lat=z, lane_deviation=z, min_ttc=z, speed=z, accel=z, steer=z,
                   forced_brake=f, induced_decel=z)
    state = SimpleNamespace(step=jnp.int32(10), wait_time=z)
    for decel, forced in [(params.hard_brake - 0.5, False), (params.hard_brake + 0.5, True)]:
        info, terminated, truncated = finish(raw.replace(success=f), state, jnp.float32(decel),
                                             params)
        assert bool(info.forced_brake) == forced
        ends = forced and counts_as_collision
        assert bool(info.collision) == ends and bool(terminated) == ends
        assert not bool(truncated)
        info, terminated, _ = finish(raw, state, jnp.float32(decel), params)  # success step
        assert bool(terminated)
        assert bool(info.success) == (not ends) and bool(info.collision) == ends


# ---------------------------------------------------------------- auto-reset
def test_auto_reset_starts_a_new_episode():
    env = IntersectionEnv("left_turn")
    params = replace_params(env.default_params, max_steps=3)
    auto = AutoReset(env)
    obs, state = auto.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(auto.step)
    seen = []
    for i in range(7):
        obs, state, _, term, trunc, info = step(jax.random.PRNGKey(i), state,
                                                jnp.array([0.5, 0.0]), params)
        seen.append((int(state.step), bool(trunc)))
        if trunc:
            assert not np.array_equal(np.asarray(info.final_obs), np.asarray(obs))
    assert seen == [(1, False), (2, False), (0, True), (1, False), (2, False), (0, True),
                    (1, False)]


# ---------------------------------------------------------------- long batched rollouts
def brake_until_the_end(env, params, batch, steps):
    keys = jax.random.split(jax.random.PRNGKey(42), batch)

    def one(key):
        _, state = env.reset(key, params)
        brake = jnp.array([-1.0, 0.0])

        def body(carry, k):
            state, done, hit, timeout = carry
            _, nxt, _, term, trunc, info = env.step(k, state, brake, params)
            live = ~done
            hit = hit | (live & (info.collision | info.off_road))
            timeout = timeout | (live & info.timeout)
            done = done | term | trunc
            state = jax.tree_util.tree_map(lambda a, b: jnp.where(live, a, b), nxt, state)
            return (state, done, hit, timeout), None

        init = (state, jnp.bool_(False), jnp.bool_(False), jnp.bool_(False))
        (state, done, hit, timeout), _ = jax.lax.scan(body, init, jax.random.split(key, steps))
        layout = layout_of(params)
        front = state.ego.y + 0.5 * params.ego.length
        return done, hit, timeout, front <= -layout.stop_line

    return jax.jit(jax.vmap(one))(keys)


def test_braking_left_turn_ego_is_never_hit_and_times_out():
    env = IntersectionEnv("left_turn")
    params = env.default_params
    done, hit, timeout, behind = brake_until_the_end(env, params, 1024, int(params.max_steps))
    assert np.all(done) and np.all(timeout) and np.all(behind)
    assert not np.any(hit)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_long_random_rollouts_stay_finite_and_on_routes(scenario):
    """1024 envs x 256 steps per scenario: half a million env steps over both scenarios, each
    env through the whole of an episode and into the next (AutoReset)."""
    env = IntersectionEnv(scenario)
    auto = AutoReset(env)
    params = env.default_params
    layout = layout_of(params)
    batch, steps = 1024, 256
    r = layout.routes
    max_s = (r.len_entry + r.len_mid + r.len_exit) + params.traffic.leave_after

    def run(key):
        k_reset, k_run = jax.random.split(key)
        _, state = jax.vmap(auto.reset, in_axes=(0, None))(jax.random.split(k_reset, batch),
                                                           params)

        def body(carry, k):
            state, bad = carry
            k_act, k_env = jax.random.split(k)
            act = jax.random.uniform(k_act, (batch, 2), minval=-1.0, maxval=1.0)
            obs, state, reward, term, trunc, info = jax.vmap(
                auto.step, in_axes=(0, 0, 0, None))(jax.random.split(k_env, batch), state,
                                                    act, params)
            veh, ego = state.vehicles, state.ego
            floats = [x for x in jax.tree_util.tree_leaves((state, obs, reward, info))
                      if jnp.issubdtype(x.dtype, jnp.floating)]
            vx, vy, vh = jax.vmap(lambda v: vehicle_poses(layout, v))(veh)
            on_road = on_drivable_surface(layout, vx, vy)
            s_ok = (veh.s >= 0.0) & (veh.s <= max_s[veh.route])
            pair = boxes_overlap(vx[..., :, None], vy[..., :, None], vh[..., :, None],
                                 veh.length[..., :, None], veh.width[..., :, None],
                                 vx[..., None, :], vy[..., None, :], vh[..., None, :],
                                 veh.length[..., None, :], veh.width[..., None, :])
            n = veh.s.shape[-1]
            both = veh.valid[..., :, None] & veh.valid[..., None, :] & ~jnp.eye(n, dtype=bool)
            new = {
                "not_finite": sum(jnp.sum(~jnp.isfinite(x)) for x in floats),
                "negative_speed": jnp.sum(ego.speed < 0.0) + jnp.sum(veh.speed < 0.0),
                "off_route": jnp.sum(veh.valid & ~(s_ok & on_road)),
                "bg_overlap": jnp.sum(pair & both),
                "obs_out_of_range": jnp.sum(jnp.abs(obs) > 10.0),
                "episodes": jnp.sum(term | trunc),
            }
            bad = {k: bad[k] + new[k] for k in bad}
            return (state, bad), None

        zero = dict.fromkeys(("not_finite", "negative_speed", "off_route", "bg_overlap",
                              "obs_out_of_range", "episodes"), jnp.int32(0))
        (_, bad), _ = jax.lax.scan(body, (state, zero), jax.random.split(k_run, steps))
        return bad

    bad = {k: int(v) for k, v in jax.jit(run)(jax.random.PRNGKey(0)).items()}
    episodes = bad.pop("episodes")
    assert bad == dict.fromkeys(bad, 0), bad
    assert episodes > batch // 10, "random actions end episodes (auto-reset exercised)"


@pytest.mark.parametrize("params_batched", [False, True])
def test_step_batch_equals_vmapped_auto_reset(params_batched):
    """The compacted reset gives exactly the results of vmap(AutoReset.step)."""
    env = IntersectionEnv("left_turn")
    auto = AutoReset(env)
    batch, steps = 64, 24
    # Dense traffic, so that some episodes end before the step limit (the compacted branch).
    base = replace_params(env.default_params, max_steps=7, density=90.0, entry_gap_mean=11.0)
    if params_batched:
        params = stack_params([replace_params(base, max_steps=5 + i % 4) for i in range(batch)])
        p_axis = 0
    else:
        params, p_axis = base, None
    keys0 = jax.random.split(jax.random.PRNGKey(0), batch)
    _, state0 = jax.jit(jax.vmap(auto.reset, in_axes=(0, p_axis)))(keys0, params)
    v_step = jax.vmap(auto.step, in_axes=(0, 0, 0, p_axis))

    def run(use_batch):
        def body(state, k):
            k_act, k_env = jax.random.split(k)
            act = jax.random.uniform(k_act, (batch, 2), minval=-1.0, maxval=1.0)
            keys = jax.random.split(k_env, batch)
            if use_batch:
                out = auto.step_batch(keys, state, act, params, params_batched=params_batched,
                                      max_resets=3)
            else:
                out = v_step(keys, state, act, params)
            obs, state, reward, term, trunc, info = out
            return state, (obs, reward, term | trunc, info.final_obs, state.ego.x,
                           state.vehicles.s)

        return jax.lax.scan(body, state0, jax.random.split(jax.random.PRNGKey(1), steps))[1]

    ref, fast = jax.jit(lambda: run(False))(), jax.jit(lambda: run(True))()
    done = np.asarray(ref[2])
    per_step = done.sum(axis=1)
    assert per_step.max() > 3, "the full-reset branch ran"
    assert np.any((per_step > 0) & (per_step <= 3)), "the compacted branch ran"
    np.testing.assert_array_equal(done, np.asarray(fast[2]))
    # Same keys, same scenes; floats may differ in the last bit (differently fused code).
    for a, b in zip(ref, fast, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("scenario", ["left_turn", "go_straight"])
def test_conflict_observation_appends_clipped_gaps_and_zero_padding(scenario):
    env = IntersectionEnv(scenario, observation="conflict")
    paper = IntersectionEnv(scenario)
    params = replace_params(env.default_params, density=5.0)  # sparse: some targets missing
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    obs, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    base, _ = jax.jit(jax.vmap(paper.reset, in_axes=(0, None)))(keys, params)
    assert obs.shape == (64, 30) and env.observation_size == 30
    # The paper's features come first; the left turn's conflict targets may be other cars
    # (they include the oncoming left-turners), go straight's are the same roles.
    same = slice(0, 24) if scenario == "go_straight" else slice(0, 6)
    np.testing.assert_array_equal(obs[:, same], base[:, same])
    gaps = np.asarray(obs[:, 24:]).reshape(64, 3, 2)
    present = np.asarray(obs[:, 6:24]).reshape(64, 3, 6)[..., 0] > 0
    assert present.any() and (~present).any()
    assert np.all(np.abs(gaps) <= 2.0)
    assert np.all(gaps[~present] == 0.0) and np.any(gaps[present] != 0.0)


@pytest.mark.parametrize("scenario", ["left_turn", "go_straight"])
def test_conflict_time_observation_is_conflict_plus_arrival_times(scenario):
    from hybridhrl.env.observation import ARRIVAL_MIN_SPEED, DIST_SCALE, TTC_MAX, V_SCALE

    env = IntersectionEnv(scenario, observation="conflict_time")
    conflict = IntersectionEnv(scenario, observation="conflict")
    params = replace_params(env.default_params, density=5.0)
    keys = jax.random.split(jax.random.PRNGKey(1), 64)
    obs, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    base, _ = jax.jit(jax.vmap(conflict.reset, in_axes=(0, None)))(keys, params)
    assert obs.shape == (64, 33) and env.observation_size == 33
    np.testing.assert_array_equal(obs[:, :30], base)
    tgt = np.asarray(obs[:, 6:24]).reshape(64, 3, 6)
    present, speed = tgt[..., 0] > 0, tgt[..., 1] * V_SCALE
    car_gap = np.asarray(obs[:, 24:30]).reshape(64, 3, 2)[..., 0] * DIST_SCALE
    want = np.clip(car_gap / np.maximum(speed, ARRIVAL_MIN_SPEED) / TTC_MAX, -1, 1) * present
    unclipped = np.abs(car_gap) < 2.0 * DIST_SCALE - 1e-3  # the gap feature itself not clipped
    np.testing.assert_allclose(obs[:, 30:][unclipped], want[unclipped], rtol=1e-4, atol=1e-5)
    assert np.all(np.abs(obs[:, 30:]) <= 1.0) and np.all(obs[:, 30:][~present] == 0.0)
    assert np.any(obs[:, 30:][present] != 0.0)


def test_arrival_time_closed_form():
    from hybridhrl.env.observation import TTC_MAX, arrival_time

    got = arrival_time(jnp.array([20.0, -5.0, 10.0, 500.0]), jnp.array([10.0, 5.0, 0.0, 1.0]))
    np.testing.assert_allclose(got, [2.0 / TTC_MAX, -1.0 / TTC_MAX, 1.0, 1.0], rtol=1e-6)
