"""Human drivers: parameter draws, reaction-time perception of the ego, braking caps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.sim import drivers as drv
from hybridhrl.sim.bicycle import make_ego
from hybridhrl.sim.collision import boxes_overlap
from hybridhrl.sim.drivers import DriverParams, Drivers, constant_drivers
from hybridhrl.sim.idm import IDMParams
from hybridhrl.sim.layout import SOUTH, STRAIGHT_INNER, make_layout, pose_on_route, route_id
from hybridhrl.sim.signal import GREEN
from hybridhrl.sim.traffic import TrafficParams, ego_induced_decel, step_traffic
from hybridhrl.sim.vehicles import Vehicles

DT = 0.1
GREEN_ALL = jnp.array([GREEN] * 4)
P = TrafficParams()
ROUTE = route_id(SOUTH, STRAIGHT_INNER)  # northbound at x = 1.75, y = s - 80
FAR = make_ego(500.0, 500.0, 0.0, 0.0)
LAYOUT = make_layout(3.5, 80.0, 1.0)


def one_car(s, speed, reaction_time, brake_cap, late_yield=False):
    d = constant_drivers(1, P.idm, reaction_time=reaction_time, brake_cap=brake_cap)
    d = Drivers(**{**d.__dict__, "late_yield": jnp.array([late_yield])})
    f = lambda v, t=jnp.float32: jnp.asarray([v], t)  # noqa: E731
    return Vehicles(route=f(ROUTE, jnp.int32), s=f(s), speed=f(speed), accel=f(0.0),
                    desired_speed=f(speed), length=f(4.5), width=f(1.8), valid=f(True, bool),
                    held=f(False, bool), recycle=f(False, bool), entry_gap=f(20.0),
                    driver=d, ego_leader=f(False, bool))


def drive(veh, ego_at_step, steps):
    """Step one scene with the env's history bookkeeping; `ego_at_step(k)` is the ego
    (EgoState) during step k. Returns the stacked vehicles after each step."""
    egos = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[ego_at_step(k) for k in range(steps)])
    history = drv.pose_history(ego_at_step(0), DT)

    def body(carry, ego):
        veh, history = carry
        seen = drv.push_pose(history, ego)
        veh = step_traffic(LAYOUT, veh, seen, 4.5, 1.8, GREEN_ALL, P, DT)
        return (veh, seen), veh

    return jax.lax.scan(body, (veh, history), egos)[1]


def cut_in(d_gap, v, tau, cap, s_car=5.0, t0=3, steps=120):
    """The ego appears standing in the car's lane at bumper gap `d_gap` ahead at step t0."""
    y_ego = s_car + v * t0 * DT + 2.25 + d_gap + 2.25 - 80.0
    stand = make_ego(1.75, y_ego, np.pi / 2, 0.0)
    traj = drive(one_car(s_car, v, tau, cap), lambda k: stand if k >= t0 else FAR, steps)
    x, y, h = pose_on_route(LAYOUT.routes, traj.route, traj.s)
    hit = boxes_overlap(x[:, 0], y[:, 0], h[:, 0], 4.5, 1.8, stand.x, stand.y, stand.heading,
                        4.5, 1.8)
    return traj, np.asarray(hit), float(traj.s[t0 - 1, 0])


@pytest.mark.parametrize("v, tau, cap", [(12.0, 1.0, 5.0), (14.0, 1.5, 4.0), (8.0, 0.8, 7.0)])
def test_cut_in_closed_form_reaction_plus_braking_distance(v, tau, cap):
    """A car at speed v, reaction time tau and braking cap b stops within v tau + v^2 / (2 b)
    of the moment the ego blocks its lane, and hits an ego standing clearly nearer."""
    bound = v * tau + v * v / (2.0 * cap)
    margin = 0.5
    traj, hit, s_block = cut_in(bound + margin, v, tau, cap)
    lag = int(round(tau / DT))
    t0 = 3
    speed = np.asarray(traj.speed[:, 0])
    # No reaction before the reaction time is over, braking at the cap (not harder) after.
    np.testing.assert_allclose(speed[: t0 + lag], v, atol=1e-3)
    assert speed[t0 + lag] < v - 0.5 * cap * DT
    assert float(np.min(np.asarray(traj.accel[:, 0]))) >= -cap - 1e-4
    assert speed[-1] == 0.0 and not hit.any()
    travelled = float(traj.s[-1, 0]) - s_block
    assert travelled <= bound + margin
    assert np.all(np.asarray(traj.ego_leader[t0 + lag:, 0])[speed[t0 + lag:] > 0])
    # Clearly nearer than the reaction-plus-braking distance: a collision.
    _, hit, _ = cut_in(0.7 * bound, v, tau, cap)
    assert hit.any()


def test_instant_reaction_and_physical_limit_stop_where_humans_cannot():
    """The world before human drivers: the same cut-in at 0.7 of the human distance ends
    without a collision (tau = 0, braking at 8 m/s^2)."""
    v, tau, cap = 12.0, 1.0, 5.0
    bound = v * tau + v * v / (2.0 * cap)
    _, hit, _ = cut_in(0.7 * bound, v, 0.0, 8.0)
    assert not hit.any()


def test_ego_leader_flag_and_induced_decel():
    v = 12.0
    traj, _, _ = cut_in(20.0, v, 0.5, 6.0, steps=60)
    induced = np.asarray(jax.vmap(ego_induced_decel)(traj))
    lead = np.asarray(traj.ego_leader[:, 0])
    acc = np.asarray(traj.accel[:, 0])
    np.testing.assert_allclose(induced, np.where(lead, np.maximum(-acc, 0.0), 0.0))
    assert induced.max() > 4.0 and not lead[:8].any()
    # A far ego is nobody's leader.
    far = drive(one_car(5.0, v, 0.5, 6.0), lambda k: FAR, 20)
    assert not np.asarray(far.ego_leader).any()
    assert float(np.max(np.asarray(jax.vmap(ego_induced_decel)(far)))) == 0.0


@pytest.mark.parametrize("late", [False, True])
def test_late_yielders_ignore_a_shallow_intrusion(late):
    """The ego stands beside the lane with its box reaching `depth` past the car's side into
    its path; late yielders react only beyond DriverParams.late_yield_depth (1 m)."""
    half_lane_gap = 0.5 * 1.8 + 0.5 * 1.8  # centre distance at which the boxes just touch

    def leader_seen(depth):
        x_ego = 1.75 + half_lane_gap - depth  # ego heading north, to the car's right
        ego = make_ego(x_ego, 10.0 - 80.0 + 30.0, np.pi / 2, 0.0)
        traj = drive(one_car(10.0, 10.0, 0.0, 8.0, late_yield=late), lambda k: ego, 3)
        return bool(traj.ego_leader[0, 0])

    assert leader_seen(0.5) == (not late)
    assert leader_seen(1.5)
    assert not leader_seen(-0.5)  # 0.5 m of clearance: more than the 0.3 m margin


# ---------------------------------------------------------------- draws
def test_late_yield_share_and_bounds_over_many_draws():
    p = DriverParams(late_yield_share=0.2)
    idm = TrafficParams().idm
    n = 20_000
    d = drv.draw_drivers(jax.random.PRNGKey(0), 7, p, idm, n)
    share = float(np.mean(np.asarray(d.late_yield)))
    sigma = np.sqrt(0.2 * 0.8 / n)
    assert abs(share - 0.2) < 4.0 * sigma, share
    for name, centre, spread in [
        ("time_headway", idm.time_headway, p.time_headway_spread),
        ("min_gap", idm.min_gap, p.min_gap_spread),
        ("max_accel", idm.max_accel, p.max_accel_spread),
        ("comfort_decel", idm.comfort_decel, p.comfort_decel_spread),
        ("reaction_time", p.reaction_time, p.reaction_time_spread),
        ("brake_cap", p.brake_cap, p.brake_cap_spread),
    ]:
        x = np.asarray(getattr(d, name))
        assert x.min() >= centre - spread - 1e-6 and x.max() <= centre + spread + 1e-6, name
        # Spread over the whole range, centred.
        assert x.max() - x.min() > 1.5 * spread, name
        assert abs(x.mean() - centre) < 0.05 * spread + 1e-6, name
    # Different keys and salts give different drivers; the same ones the same drivers.
    again = drv.draw_drivers(jax.random.PRNGKey(0), 7, p, idm, n)
    other = drv.draw_drivers(jax.random.PRNGKey(0), 8, p, idm, n)
    np.testing.assert_array_equal(again.reaction_time, d.reaction_time)
    assert not np.array_equal(other.reaction_time, d.reaction_time)


@pytest.mark.parametrize("share", [0.0, 0.05, 0.5, 1.0])
def test_late_yield_share_is_vmappable_and_exact_at_the_ends(share):
    draw = jax.jit(lambda s: drv.draw_drivers(jax.random.PRNGKey(1), 3, DriverParams(
        late_yield_share=s), IDMParams(), 20_000).late_yield.mean())
    got = float(draw(jnp.float32(share)))
    assert abs(got - share) < 4.0 * np.sqrt(max(share * (1 - share), 1e-12) / 20_000) + 1e-9


def test_zero_spread_gives_the_centre_exactly():
    idm = IDMParams(max_accel=1.5, comfort_decel=2.0, time_headway=1.5)
    p = DriverParams(time_headway_spread=0.0, min_gap_spread=0.0, max_accel_spread=0.0,
                     comfort_decel_spread=0.0, reaction_time=0.0, reaction_time_spread=0.0,
                     brake_cap=8.0, brake_cap_spread=0.0, late_yield_share=0.0)
    d = drv.draw_drivers(jax.random.PRNGKey(2), 1, p, idm, 64)
    want = constant_drivers(64, idm)
    for a, b in zip(jax.tree_util.tree_leaves(d), jax.tree_util.tree_leaves(want), strict=True):
        np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------- history
def test_history_rows_are_past_poses_and_lag_rounds_the_reaction_time():
    ego = make_ego(1.0, 2.0, 0.5, 3.0)
    hist = drv.pose_history(ego, DT)
    assert hist.shape == (drv.EGO_HISTORY_STEPS, 4)
    # Driving backwards along the heading at constant speed.
    k = np.arange(1, drv.EGO_HISTORY_STEPS + 1)
    np.testing.assert_allclose(hist[:, 0], 1.0 - k * DT * 3.0 * np.cos(0.5), rtol=1e-5)
    np.testing.assert_allclose(hist[:, 1], 2.0 - k * DT * 3.0 * np.sin(0.5), rtol=1e-5)
    seen = drv.push_pose(hist, ego)
    np.testing.assert_array_equal(seen[0], [1.0, 2.0, 0.5, 3.0])
    np.testing.assert_array_equal(seen[1:], hist[:-1])
    lags = drv.reaction_lag(jnp.array([0.0, 0.04, 0.06, 1.0, 1.55, 99.0]), DT)
    np.testing.assert_array_equal(lags, [0, 0, 1, 10, 16, drv.EGO_HISTORY_STEPS - 1])
    got = drv.perceived_ego(seen, jnp.array([0.0, 1.0]), DT)
    np.testing.assert_array_equal(got.x, [seen[0, 0], seen[10, 0]])
    np.testing.assert_array_equal(got.speed, [3.0, 3.0])


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize("kwargs, match", [
    ({"time_headway_spread": -0.1}, r"DriverParams\.time_headway_spread .*allowed \[0\.0"),
    ({"reaction_time_spread": -1.0}, r"DriverParams\.reaction_time_spread"),
    ({"reaction_time": 0.5, "reaction_time_spread": 0.6},
     r"DriverParams\.reaction_time - reaction_time_spread .*allowed \[0\.0"),
    ({"desired_speed": 3.0, "desired_speed_spread": 3.0},
     r"DriverParams\.desired_speed - desired_speed_spread .*allowed \(0\.0"),
    ({"brake_cap": 1.0, "brake_cap_spread": 1.5}, r"DriverParams\.brake_cap - brake_cap_spread"),
    ({"late_yield_share": 1.5}, r"DriverParams\.late_yield_share .*allowed \[0\.0, 1\.0\]"),
    ({"late_yield_share": -0.1}, r"DriverParams\.late_yield_share"),
    ({"late_yield_depth": -1.0}, r"DriverParams\.late_yield_depth"),
])
def test_driver_params_reject_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DriverParams(**kwargs)


@pytest.mark.parametrize("drivers, match", [
    (DriverParams(max_accel_spread=2.0),
     r"DriverParams\.max_accel_spread .*allowed \[0\.0, 1\.25\)"),
    (DriverParams(comfort_decel_spread=1.75), r"DriverParams\.comfort_decel_spread"),
    (DriverParams(min_gap_spread=2.5), r"DriverParams\.min_gap_spread"),
    (DriverParams(time_headway_spread=1.5), r"DriverParams\.time_headway_spread"),
    (DriverParams(brake_cap=7.0, brake_cap_spread=1.5),
     r"DriverParams\.brake_cap \+ brake_cap_spread .*allowed \[0\.0, 8\.0\]"),
])
def test_traffic_params_reject_spreads_beyond_their_centres(drivers, match):
    with pytest.raises(ValueError, match=match):
        TrafficParams(drivers=drivers)
