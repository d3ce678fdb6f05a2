"""The human-driver world through the env: forced brakes, smooth background traffic, long
rollouts, late yielders over many spawns, and the new parameter checks."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl import AutoReset, IntersectionEnv, default_params
from hybridhrl.env.params import LEGACY_WORLD
from hybridhrl.scenarios import SCENARIO_NAMES, SceneParams
from hybridhrl.sim.bicycle import make_ego
from hybridhrl.sim.drivers import EGO_HISTORY_STEPS, pose_history
from hybridhrl.sim.layout import SOUTH, STRAIGHT_OUTER, route_id

HARD = 4.0  # [m/s^2] EnvParams.hard_brake's default


def far_away(state, dt=0.1):
    """The ego (and its history) parked at x = y = 500 m, where it blocks no route."""
    ego = make_ego(500.0, 500.0, 0.0, 0.0)
    return eqx.tree_at(lambda s: (s.ego, s.ego_history), state, (ego, pose_history(ego, dt)))


REACTION, CAP = 1.0, 6.0  # [s], [m/s^2] the scripted car's driver


def one_car_and_ego(state, car_s, car_speed, ego, history):
    """Only slot 0 holds a car, northbound in the south outer lane, its driver reacting in
    REACTION and braking for the ego at CAP; the ego and its past set."""
    veh = state.vehicles
    n = veh.s.shape[0]
    first = jnp.arange(n) == 0
    veh = eqx.tree_at(
        lambda v: (v.route, v.s, v.speed, v.desired_speed, v.valid, v.held, v.recycle,
                   v.driver.reaction_time, v.driver.brake_cap, v.driver.late_yield),
        veh,
        (jnp.full(n, route_id(SOUTH, STRAIGHT_OUTER), jnp.int32), jnp.full(n, car_s),
         jnp.full(n, car_speed), jnp.full(n, car_speed), first, jnp.zeros(n, bool),
         jnp.zeros(n, bool), jnp.full(n, REACTION), jnp.full(n, CAP), jnp.zeros(n, bool)),
    )
    return eqx.tree_at(lambda s: (s.vehicles, s.ego, s.ego_history), state, (veh, ego, history))


def run_fixed(env, params, state, steps, action=(0.0, 0.0)):
    def body(state, k):
        _, state, _, _, _, info = env.step(k, state, jnp.asarray(action), params)
        return state, (info.forced_brake, info.induced_decel, info.collision)

    return jax.lax.scan(body, state, jax.random.split(jax.random.PRNGKey(0), steps))[1]


# ---------------------------------------------------------------- forced brake
@pytest.fixture(scope="module")
def straight():
    env = IntersectionEnv("go_straight")
    params = env.default_params
    _, state = env.reset(jax.random.PRNGKey(0), params)
    return env, params, state


def test_forced_brake_fires_on_a_cut_in(straight):
    """The ego appears standing 15 m ahead of a car at 12 m/s, well inside its reaction-plus-
    braking distance (12 + 12 m): once the driver has seen it, after its reaction time, it
    brakes at its cap (and still hits the ego)."""
    env, params, state = straight
    x_lane = 1.5 * float(params.lane_width)
    car_s = 10.0
    ego = make_ego(x_lane, car_s - 80.0 + 2.25 + 15.0 + 2.25, np.pi / 2, 0.0)
    far = pose_history(make_ego(500.0, 500.0, 0.0, 0.0), params.dt)
    state = one_car_and_ego(state, car_s, 12.0, ego, far)
    forced, induced, hit = map(np.asarray, jax.jit(
        lambda s: run_fixed(env, params, s, 40))(state))
    assert hit.any()
    assert forced.any() and induced.max() > HARD
    np.testing.assert_array_equal(forced, induced > HARD)
    assert int(np.argmax(forced)) == int(round(REACTION / params.dt))
    np.testing.assert_allclose(induced.max(), CAP, rtol=1e-5)


def test_forced_brake_does_not_fire_on_a_clean_merge(straight):
    """The ego merges 45 m ahead of a car at 12 m/s and keeps that speed."""
    env, params, state = straight
    x_lane = 1.5 * float(params.lane_width)
    car_s = 10.0
    ego = make_ego(x_lane, car_s - 80.0 + 45.0, np.pi / 2, 12.0)
    state = one_car_and_ego(state, car_s, 12.0, ego, pose_history(ego, params.dt))
    forced, induced, hit = map(np.asarray, jax.jit(
        lambda s: run_fixed(env, params, s, 40))(state))
    assert not forced.any() and not hit.any()
    assert induced.max() < 1.0


def test_info_has_the_safety_signals_and_hard_brake_is_a_param(straight):
    env, params, state = straight
    _, _, _, _, _, info = env.step(jax.random.PRNGKey(1), state, jnp.zeros(2), params)
    assert info.forced_brake.dtype == jnp.bool_ and info.forced_brake.shape == ()
    assert info.induced_decel.dtype == jnp.float32 and float(info.induced_decel) >= 0.0
    # The threshold is a vmappable number: a cut-in forced brake disappears above the cap.
    x_lane = 1.5 * float(params.lane_width)
    ego = make_ego(x_lane, 10.0 - 80.0 + 19.5, np.pi / 2, 0.0)
    far = pose_history(make_ego(500.0, 500.0, 0.0, 0.0), params.dt)
    cut = one_car_and_ego(state, 10.0, 12.0, ego, far)
    run = jax.jit(lambda p: run_fixed(env, p, cut, 40)[0].any())
    hb = jnp.array([4.0, 9.0])
    both = jax.vmap(lambda h: run(eqx.tree_at(lambda p: p.hard_brake, params, h)))(hb)
    np.testing.assert_array_equal(np.asarray(both), [True, False])


# ---------------------------------------------------------------- smooth background traffic
EPISODES, STEPS = 500, 300


def background_hard_brakes(scenario, params):
    """Share of EPISODES episodes of STEPS steps, ego parked far away, in which some
    background car brakes harder than HARD."""
    env = IntersectionEnv(scenario)

    def episode(key):
        k0, k1 = jax.random.split(key)
        _, state = env.reset(k0, params)

        def body(state, k):
            _, state, *_ = env.step(k, far_away(state, params.dt), jnp.zeros(2), params)
            veh = state.vehicles
            return state, jnp.min(jnp.where(veh.valid & ~veh.held, veh.accel, 0.0))

        _, hardest = jax.lax.scan(body, far_away(state, params.dt),
                                  jax.random.split(k1, STEPS))
        return jnp.min(hardest)

    keys = jax.random.split(jax.random.PRNGKey(2024), EPISODES)
    hardest = np.asarray(jax.jit(jax.vmap(episode))(keys))
    return float(np.mean(hardest < -HARD))


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_background_traffic_alone_brakes_hard_in_under_one_percent_of_episodes(scenario):
    share = background_hard_brakes(scenario, default_params(scenario))
    assert share < 0.01, share


# ---------------------------------------------------------------- long rollouts
@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_a_million_random_steps_stay_finite_with_nonnegative_speeds(scenario):
    """1024 envs x 500 random-action steps with auto-reset (AutoReset.step_batch) per
    scenario: a million over both."""
    env = IntersectionEnv(scenario)
    auto = AutoReset(env)
    params = env.default_params
    batch, steps = 1024, 500

    def run(key):
        k0, k1 = jax.random.split(key)
        _, state = jax.vmap(auto.reset, in_axes=(0, None))(jax.random.split(k0, batch), params)

        def body(carry, k):
            state, bad = carry
            ka, ke = jax.random.split(k)
            act = jax.random.uniform(ka, (batch, 2), minval=-1.0, maxval=1.0)
            obs, state, reward, term, trunc, info = auto.step_batch(
                jax.random.split(ke, batch), state, act, params)
            floats = [x for x in jax.tree_util.tree_leaves((state, obs, reward, info))
                      if jnp.issubdtype(x.dtype, jnp.floating)]
            new = {
                "not_finite": sum(jnp.sum(~jnp.isfinite(x)) for x in floats),
                "negative_speed": jnp.sum(state.ego.speed < 0.0)
                + jnp.sum(state.vehicles.speed < 0.0),
                "negative_induced": jnp.sum(info.induced_decel < 0.0),
                "forced": jnp.sum(info.forced_brake),
                "episodes": jnp.sum(term | trunc),
            }
            return (state, {k: bad[k] + new[k] for k in bad}), None

        zero = dict.fromkeys(("not_finite", "negative_speed", "negative_induced", "forced",
                              "episodes"), jnp.int32(0))
        return jax.lax.scan(body, (state, zero), jax.random.split(k1, steps))[0][1]

    got = {k: int(v) for k, v in jax.jit(run)(jax.random.PRNGKey(3)).items()}
    assert got["not_finite"] == 0 and got["negative_speed"] == 0, got
    assert got["negative_induced"] == 0, got
    assert got["episodes"] > batch // 2 and got["forced"] > 0, got  # resets and cut-ins happen


# ---------------------------------------------------------------- spawned drivers
@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_late_yielders_are_their_share_of_spawned_drivers(scenario):
    env = IntersectionEnv(scenario)
    share = 0.3
    params = default_params(scenario, **{"drivers.late_yield_share": share})
    keys = jax.random.split(jax.random.PRNGKey(9), 2000)
    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    veh = state.vehicles
    flowing = np.asarray(veh.valid & ~veh.held)
    late = np.asarray(veh.driver.late_yield)[flowing]
    sigma = np.sqrt(share * (1 - share) / late.size)
    assert late.size > 5000 and abs(late.mean() - share) < 4.0 * sigma, (late.size, late.mean())
    # Every driver quantity within its distribution's bounds.
    d, idm = params.traffic.drivers, params.traffic.idm
    for name, centre, spread in [("reaction_time", d.reaction_time, d.reaction_time_spread),
                                 ("brake_cap", d.brake_cap, d.brake_cap_spread),
                                 ("time_headway", idm.time_headway, d.time_headway_spread)]:
        x = np.asarray(getattr(veh.driver, name))[flowing]
        assert x.min() >= centre - spread - 1e-6 and x.max() <= centre + spread + 1e-6
    v0 = np.asarray(veh.desired_speed)[flowing]
    assert v0.min() >= d.desired_speed - d.desired_speed_spread - 1e-6
    assert v0.max() <= d.desired_speed + d.desired_speed_spread + 1e-6


# ---------------------------------------------------------------- checks
@pytest.mark.parametrize("overrides, match", [
    ({"dt": 0.04},
     r"DriverParams\.reaction_time \+ reaction_time_spread = .*1\.5.* allowed \[0\.0, 1\.24"),
    ({"drivers.reaction_time": 3.0, "drivers.reaction_time_spread": 0.2},
     r"DriverParams\.reaction_time \+ reaction_time_spread"),
    ({"min_spacing": 5.9}, r"SceneParams\.min_spacing = 5\.9 is out of range; allowed \(6\.0"),
    ({"min_spacing": 6.4, "drivers.min_gap_spread": 0.0}, r"SceneParams\.min_spacing .*\(6\.5"),
    ({"lane_width": 2.0}, r"EnvParams\.lane_width = 2\.0 is out of range; allowed \(2\.8"),
    ({"lane_width": 3.5, "vehicle_length": 9.0, "min_spacing": 12.0},
     r"EnvParams\.lane_width .*allowed \(4\.2"),
    ({"hard_brake": 0.0}, r"EnvParams\.hard_brake"),
    ({"hard_brake": -1.0}, r"EnvParams\.hard_brake"),
    ({"turn_decel_share": 0.0}, r"TrafficParams\.turn_decel_share"),
])
def test_impossible_worlds_are_rejected(overrides, match):
    with pytest.raises(ValueError, match=match):
        default_params("left_turn", **overrides)


def test_min_spacing_must_exceed_a_car_length():
    with pytest.raises(ValueError, match=r"SceneParams\.min_spacing = 1\.0 .*allowed \(4\.5"):
        SceneParams(min_spacing=1.0)


def test_the_checks_accept_the_defaults_and_the_legacy_world():
    for scenario in SCENARIO_NAMES:
        default_params(scenario)
        default_params(scenario, **LEGACY_WORLD)
    # The history holds (H - 1) dt of reaction time: 3.1 s at dt = 0.1 s.
    assert EGO_HISTORY_STEPS == 32
    default_params("left_turn", dt=0.05)  # 1.55 s: the default drivers still fit
