"""Background traffic: leaders, platoons, the ego as leader, red lights, leaving, re-entry."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridhrl.sim import idm
from hybridhrl.sim.bicycle import make_ego
from hybridhrl.sim.drivers import (
    constant_drivers,
    desired_speed_bounds,
    pose_history,
    push_pose,
)
from hybridhrl.sim.layout import (
    EAST,
    LEFT_TURN,
    NORTH,
    SOUTH,
    STRAIGHT_INNER,
    STRAIGHT_OUTER,
    pose_on_route,
    route_id,
)
from hybridhrl.sim.signal import GREEN, RED
from hybridhrl.sim.traffic import (
    LATERAL_MARGIN,
    TrafficParams,
    leader_gaps,
    redraw_hidden,
    reenter,
    step_traffic,
    yield_deceleration,
)
from hybridhrl.sim.vehicles import Vehicles

P = TrafficParams()
GREEN_ALL = jnp.array([GREEN] * 4)
RED_SOUTH = jnp.array([RED, GREEN, RED, GREEN])
FAR_EGO = make_ego(500.0, 500.0, 0.0, 0.0)
DT = 0.1


def still(ego):
    """The ego's pose history when it has stood at `ego` for the whole history."""
    return push_pose(pose_history(make_ego(ego.x, ego.y, ego.heading, 0.0), DT), ego)


FAR_SEEN = still(FAR_EGO)


def cars(route, s, speed, v0=12.0, valid=True, held=False, recycle=False, drivers=None):
    """Cars with the centre driver of P.idm, instant reactions and the physical braking limit
    (`drivers` replaces them)."""
    s = jnp.asarray(s, jnp.float32)
    n = s.shape[0]
    full = lambda v, dt=jnp.float32: jnp.broadcast_to(jnp.asarray(v, dt), (n,))  # noqa: E731
    return Vehicles(
        route=full(route, jnp.int32), s=s, speed=full(speed), accel=full(0.0),
        desired_speed=full(v0), length=full(4.5), width=full(1.8), valid=full(valid, bool),
        held=full(held, bool), recycle=full(recycle, bool), entry_gap=full(20.0),
        driver=constant_drivers(n, P.idm) if drivers is None else drivers,
        ego_leader=full(False, bool),
    )


def run(layout, veh, steps, ego=FAR_EGO, signals=GREEN_ALL, p=P):
    seen = still(ego)

    def body(v, _):
        v = step_traffic(layout, v, seen, 4.5, 1.8, signals, p, DT)
        return v, v

    return jax.lax.scan(body, veh, None, length=steps)


def test_leader_on_the_same_route_and_bumper_gap(layout):
    veh = cars(route_id(SOUTH, STRAIGHT_INNER), [10.0, 30.0, 60.0], [5.0, 6.0, 7.0])
    gap, lead_speed = leader_gaps(layout, veh)
    np.testing.assert_allclose(gap, [15.5, 25.5, idm.FREE_GAP])
    np.testing.assert_allclose(lead_speed, [6.0, 7.0, 7.0])


def test_cars_in_other_lanes_are_not_leaders(layout):
    veh = Vehicles(**{**cars(0, [10.0, 20.0], 5.0).__dict__,
                      "route": jnp.array([route_id(SOUTH, STRAIGHT_INNER),
                                          route_id(SOUTH, STRAIGHT_OUTER)], jnp.int32)})
    gap, _ = leader_gaps(layout, veh)
    np.testing.assert_allclose(gap, idm.FREE_GAP)


def test_same_entry_lane_and_merging_exit_lane_lead(layout):
    # A straight car and a left-turner share the south inner entry lane.
    routes = jnp.array([route_id(SOUTH, STRAIGHT_INNER), route_id(SOUTH, LEFT_TURN)], jnp.int32)
    veh = Vehicles(**{**cars(0, [10.0, 30.0], 5.0).__dict__, "route": routes})
    gap, _ = leader_gaps(layout, veh)
    np.testing.assert_allclose(gap[0], 15.5)
    # The north straight-inner car and the east left-turner both exit south, inner lane.
    r = layout.routes
    east_left = route_id(EAST, LEFT_TURN)
    north_straight = route_id(NORTH, STRAIGHT_INNER)
    assert int(r.exit_lane[east_left]) == int(r.exit_lane[north_straight])
    exit_start_a = float(r.len_entry[north_straight] + r.len_mid[north_straight])
    exit_start_b = float(r.len_entry[east_left] + r.len_mid[east_left])
    routes = jnp.array([north_straight, east_left], jnp.int32)
    s = jnp.array([exit_start_a + 5.0, exit_start_b + 20.0])
    veh = Vehicles(**{**cars(0, s, 5.0).__dict__, "route": routes})
    gap, _ = leader_gaps(layout, veh)
    np.testing.assert_allclose(gap[0], 15.0 - 4.5, atol=1e-3)
    assert float(gap[1]) == idm.FREE_GAP


def test_platoon_at_equilibrium_keeps_its_speed(layout):
    v, v0 = 8.0, 12.0
    spacing = float(idm.equilibrium_gap(v, v0, P.idm)) + 4.5
    # The followers sit at the equilibrium gap behind each other; the leader drives free.
    veh = cars(route_id(SOUTH, STRAIGHT_INNER), [50.0 - i * spacing for i in range(4)], v, v0)
    nxt = step_traffic(layout, veh, FAR_SEEN, 4.5, 1.8, GREEN_ALL, P, DT)
    np.testing.assert_allclose(nxt.accel[1:], 0.0, atol=1e-3)
    assert float(nxt.accel[0]) > 0.0  # the free leader accelerates toward v0


def test_follower_never_runs_into_a_stopped_leader(layout):
    veh = cars(route_id(SOUTH, STRAIGHT_INNER), [40.0, 0.0], [0.0, 12.0], v0=12.0)
    veh = Vehicles(**{**veh.__dict__, "held": jnp.array([True, False])})
    final, traj = run(layout, veh, 300)
    gap = traj.s[:, 0] - traj.s[:, 1] - 4.5
    assert np.all(gap > 0.0)
    assert float(final.speed[1]) < 0.05 and float(final.s[0]) == 40.0
    np.testing.assert_allclose(gap[-1], P.idm.min_gap, atol=0.5)


def test_red_light_stops_before_the_stop_line(layout):
    signals = jnp.array([RED, GREEN, RED, GREEN])
    veh = cars(route_id(SOUTH, STRAIGHT_INNER), [20.0], [12.0])
    final, traj = run(layout, veh, 300, signals=signals)
    s_line = float(layout.arm_length - layout.stop_line)
    front = np.asarray(traj.s[:, 0]) + 2.25
    assert np.all(front <= s_line + 1e-3)
    assert float(final.speed[0]) < 0.05 and front[-1] > s_line - 3.0


def test_ego_in_the_route_is_a_leader(layout):
    # Ego standing in the south inner lane at y = -20 (s = 60); the car behind must stop.
    ego = make_ego(1.75, -20.0, np.pi / 2, 0.0)
    veh = cars(route_id(SOUTH, STRAIGHT_INNER), [10.0], [12.0])
    final, traj = run(layout, veh, 200, ego=ego)
    gap = 60.0 - np.asarray(traj.s[:, 0]) - 4.5
    assert np.all(gap > 0.0) and float(final.speed[0]) < 0.05
    # An ego in the neighbouring lane does not stop it.
    ego_side = make_ego(5.25, -20.0, np.pi / 2, 0.0)
    final, _ = run(layout, veh, 200, ego=ego_side)
    assert float(final.s[0]) > 100.0


def test_cars_leave_after_their_exit_and_reenter(layout):
    rid = route_id(SOUTH, STRAIGHT_INNER)
    r = layout.routes
    end = float(r.len_entry[rid] + r.len_mid[rid]) + P.leave_after
    veh = cars(rid, [end - 1.0, 0.0 - 100.0], [10.0, 10.0], recycle=True)
    veh = Vehicles(**{**veh.__dict__, "valid": jnp.array([True, False])})
    nxt = step_traffic(layout, veh, FAR_SEEN, 4.5, 1.8, GREEN_ALL, P, DT)
    nxt = step_traffic(layout, nxt, FAR_SEEN, 4.5, 1.8, GREEN_ALL, P, DT)
    assert not bool(nxt.valid[0])
    back = reenter(jax.random.PRNGKey(0), layout, nxt, GREEN_ALL, P)
    # Both slots wait in the same lane: the lower index enters first, its rear bumper at the
    # arm end (the whole car on the map).
    np.testing.assert_array_equal(back.valid, [True, False])
    np.testing.assert_allclose(back.s[0], 0.5 * 4.5)
    # Two waiting slots in one lane: only the first enters in a step.
    veh2 = cars(rid, [0.0, 0.0], [0.0, 0.0], valid=False, recycle=True)
    once = reenter(jax.random.PRNGKey(1), layout, veh2, GREEN_ALL, P)
    np.testing.assert_array_equal(once.valid, [True, False])
    d = P.drivers
    lo, hi = d.desired_speed - d.desired_speed_spread, d.desired_speed + d.desired_speed_spread
    assert lo <= float(once.desired_speed[0]) <= hi
    assert float(once.entry_gap[0]) >= P.entry_gap_min


def test_reentry_waits_for_the_entry_gap(layout):
    rid = route_id(SOUTH, STRAIGHT_INNER)
    veh = cars(rid, [8.0, 0.0], [5.0, 0.0], valid=True, recycle=True)
    veh = Vehicles(**{**veh.__dict__, "valid": jnp.array([True, False]),
                      "entry_gap": jnp.array([20.0, 20.0])})
    out = reenter(jax.random.PRNGKey(0), layout, veh, GREEN_ALL, P)
    assert not bool(out.valid[1])  # rear of the car ahead at 5.75 m < 20 m + car length
    veh = Vehicles(**{**veh.__dict__, "s": jnp.array([30.0, 0.0])})
    # The world before human drivers: at most at the speed of the car ahead.
    legacy = TrafficParams(safe_spawn=False)
    out = reenter(jax.random.PRNGKey(0), layout, veh, GREEN_ALL, legacy)
    assert bool(out.valid[1]) and float(out.speed[1]) <= 5.0
    # Now: as fast as its stopping distance to the car ahead allows (it is 23.25 m ahead).
    out = reenter(jax.random.PRNGKey(0), layout, veh, GREEN_ALL, P)
    d = jax.tree_util.tree_map(lambda a: a[1], out.driver)
    limit = idm.safe_speed(30.0 - 2.25 - 4.5, 5.0, d.min_gap, d.time_headway, d.comfort_decel)
    assert bool(out.valid[1]) and float(out.speed[1]) > 5.0
    np.testing.assert_allclose(out.speed[1], min(float(limit), float(out.desired_speed[1])),
                               rtol=1e-6)


def test_reentry_keeps_the_stopping_distance_to_a_slow_car_and_a_red_line(layout):
    """A car entering behind a slow car (or before a red light) needs no hard braking
    (20 entries each: one compiled program, vmapped over the entries' keys)."""
    rid = route_id(SOUTH, STRAIGHT_INNER)

    @jax.jit
    def entries(keys, veh, signals):
        def one(key):
            out = reenter(key, layout, veh, signals, P)
            _, traj = run(layout, out, 200, signals=signals)
            gap = traj.s[:, 0] - traj.s[:, 1] - 4.5
            return out.valid[1], jnp.min(traj.accel[:, 1]), jnp.min(gap)
        return jax.vmap(one)(keys)

    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(20))
    for s_ahead, v_ahead, signals in ((30.0, 0.0, GREEN_ALL), (200.0, 0.0, RED_SOUTH)):
        veh = cars(rid, [s_ahead, 0.0], [v_ahead, 0.0], recycle=True)
        veh = Vehicles(**{**veh.__dict__, "valid": jnp.array([s_ahead < 100.0, False]),
                          "held": jnp.array([True, False]),
                          "recycle": jnp.array([False, True]),
                          "entry_gap": jnp.array([10.0, 10.0])})
        entered, min_accel, min_gap = (np.asarray(a) for a in entries(keys, veh, signals))
        assert entered.all()
        assert (min_accel > -4.0).all()
        assert s_ahead > 100.0 or (min_gap > 0.0).all()


def test_vehicles_stay_on_their_route_poses(layout):
    rid = route_id(NORTH, LEFT_TURN)
    veh = cars(rid, [0.0, 20.0], [10.0, 10.0])
    final, traj = run(layout, veh, 100)
    x, y, h = pose_on_route(layout.routes, traj.route, traj.s)
    assert np.all(np.isfinite(np.asarray(x))) and np.all(np.diff(np.asarray(traj.s), axis=0) >= 0)


def _crossing_gap(layout, car_s, car_speed, ego_speed, heading, clearance=1.5):
    """ego_as_leader's gap for one northbound car when the ego stands in its lane 40 m up the
    road, moving at `ego_speed` with `heading` (pi/2 is along the lane, 0 straight across)."""
    from hybridhrl.sim.drivers import EgoPose
    from hybridhrl.sim.traffic import ego_as_leader

    rid = route_id(SOUTH, STRAIGHT_INNER)
    x, y, _ = pose_on_route(layout.routes, jnp.int32(rid), jnp.float32(car_s + 40.0))
    veh = cars(rid, [car_s], car_speed)
    ego = EgoPose(x=x, y=y, heading=jnp.float32(heading), speed=jnp.float32(ego_speed))
    gap, _, _, _ = ego_as_leader(layout, veh, ego, 4.5, 1.8, jnp.full(1, -LATERAL_MARGIN),
                                 jnp.float32(clearance))
    return float(gap[0])


def test_a_crossing_ego_that_clears_in_time_is_no_leader(layout):
    # Crossing at 5 m/s straight across: out of the lane in well under a second; a car 40 m
    # back at 8 m/s arrives in about 4.5 s, so it does not brake.
    assert _crossing_gap(layout, 10.0, 8.0, 5.0, 0.0) == idm.FREE_GAP
    # The same crossing ahead of a fast car (40 m at 30 m/s: 1.2 s) is a leader,
    assert _crossing_gap(layout, 10.0, 30.0, 5.0, 0.0) < idm.FREE_GAP
    # and so is an ego standing in the lane, or merging into it along the lane (20 deg),
    assert _crossing_gap(layout, 10.0, 8.0, 0.0, 0.0) < idm.FREE_GAP
    assert _crossing_gap(layout, 10.0, 8.0, 5.0, jnp.pi / 2 - 0.35) < idm.FREE_GAP
    # and every intrusion when anticipation is off (the legacy world).
    assert _crossing_gap(layout, 10.0, 8.0, 5.0, 0.0, clearance=float("inf")) < idm.FREE_GAP


def test_reentry_treats_a_slow_ego_in_the_lane_as_the_last_car(layout):
    """A car does not enter at full speed a few metres behind a slow ego (with safe spawns)."""
    from hybridhrl.sim.drivers import EgoPose

    rid = route_id(SOUTH, STRAIGHT_INNER)
    veh = cars(rid, [0.0], 0.0, valid=False, recycle=True)
    x, y, h = pose_on_route(layout.routes, jnp.int32(rid), jnp.float32(30.0))
    slow = EgoPose(x=x, y=y, heading=h, speed=jnp.float32(2.0))
    alone = reenter(jax.random.PRNGKey(0), layout, veh, GREEN_ALL, P)
    behind = reenter(jax.random.PRNGKey(0), layout, veh, GREEN_ALL, P, slow)
    assert bool(alone.valid[0]) and bool(behind.valid[0])
    assert float(behind.speed[0]) < float(alone.speed[0]) - 3.0
    gap = 30.0 - 2.25 - 4.5 - 2.25  # ego centre 30 m up the route, both 4.5 m long
    v = float(behind.speed[0])  # the stopping distance to the ego is kept
    assert v * v / (2 * 1.75) - 2.0 ** 2 / (2 * 1.75) <= gap


@settings(max_examples=200, deadline=None)
@given(v=st.floats(0.0, 20.0), gap=st.floats(-5.0, 80.0), leaves=st.floats(0.0, 10.0),
       clearance=st.floats(0.0, 3.0))
def test_yield_deceleration_arrives_after_the_ego_left_or_stops_short(v, gap, leaves, clearance):
    """Closed forms: braking at the returned a from v, the car covers d = gap - min_gap in
    exactly T = leaves + clearance while still moving, or stops in exactly d."""
    a = float(yield_deceleration(jnp.float32(gap), jnp.float32(v), jnp.float32(leaves),
                                 jnp.float32(clearance), jnp.float32(2.0)))
    d, t = max(gap - 2.0, 0.05), max(leaves + clearance, 1e-3)
    if v - a * t >= -1e-4:  # still moving at T: covers d in T
        assert abs(v * t - 0.5 * a * t * t - d) <= 1e-3 * max(1.0, d, v * t)
    else:  # stops short: v^2 / (2 a) = d
        assert abs(v * v / (2.0 * a) - d) <= 1e-3 * max(1.0, d)


def test_yield_deceleration_is_continuous_where_the_two_laws_meet():
    # d = v T / 2: arriving at T at standstill is stopping in d: a = v / T = v^2 / (2 d).
    v, t = 10.0, 2.5
    d = v * t / 2.0
    for eps in (-1e-3, 1e-3):
        a = float(yield_deceleration(jnp.float32(d + 2.0 + eps), jnp.float32(v),
                                     jnp.float32(t), jnp.float32(0.0), jnp.float32(2.0)))
        assert abs(a - v / t) < 1e-2


def test_a_car_yields_to_a_crossing_ego_instead_of_stopping_for_it(layout):
    """An ego crossing a northbound lane at 5 m/s, 25 m ahead of a car at 10 m/s, leaves the
    lane in 0.69 s; the car arrives 2.2 s later at its speed, a hair inside the 1.5 s
    clearance. It eases off by the yield law's 0.85 m/s^2, where IDM (crossing_yield and
    ego_follow_acc off: the v1 world) brakes hard for the ego as for a car standing in the
    lane."""
    rid = route_id(SOUTH, STRAIGHT_INNER)
    veh = cars(rid, [30.0], [10.0])
    x, y, _ = pose_on_route(layout.routes, jnp.int32(rid), jnp.float32(55.0))
    ego = make_ego(x, y, 0.0, 5.0)  # heading east: straight across the lane
    seen = push_pose(pose_history(ego, DT), ego)
    yielded = step_traffic(layout, veh, seen, 4.5, 1.8, GREEN_ALL, P, DT)
    followed = step_traffic(layout, veh, seen, 4.5, 1.8, GREEN_ALL,
                            P.__class__(crossing_yield=False, ego_follow_acc=False), DT)
    gap = 25.0 - 0.9 - 2.25  # ego's half width along the lane, the car's half length
    leaves = (2.25 + 0.9 + LATERAL_MARGIN) / 5.0
    expected = float(yield_deceleration(jnp.float32(gap), jnp.float32(10.0),
                                        jnp.float32(leaves), jnp.float32(1.5),
                                        jnp.float32(2.0)))
    assert 0.5 < expected < 1.5
    assert abs(float(yielded.accel[0]) + expected) < 1e-3 and bool(yielded.ego_leader[0])
    assert float(followed.accel[0]) < -4.0 and bool(followed.ego_leader[0])


def test_a_car_stops_for_an_ego_that_stands_across_its_lane(layout):
    """An ego that does not move across is no crossing: the car stops behind it (IDM)."""
    rid = route_id(SOUTH, STRAIGHT_INNER)
    x, y, _ = pose_on_route(layout.routes, jnp.int32(rid), jnp.float32(60.0))
    final, traj = run(layout, cars(rid, [10.0], [12.0]), 200, ego=make_ego(x, y, 0.0, 0.0))
    gap = 60.0 - np.asarray(traj.s[:, 0]) - 0.9 - 2.25
    assert np.all(gap > 0.0) and float(final.speed[0]) < 0.05


def _cut_in(layout, gap, ego_speed, car_speed, p):
    """An ego just ahead of a northbound car in its lane, `gap` metres bumper to bumper, at
    constant speed for the whole history: the car's first step."""
    rid = route_id(SOUTH, STRAIGHT_INNER)
    car_s = 20.0
    x, y, h = pose_on_route(layout.routes, jnp.int32(rid), jnp.float32(car_s + gap + 4.5))
    ego = make_ego(x, y, h, ego_speed)
    seen = push_pose(pose_history(ego, DT), ego)
    veh = cars(rid, [car_s], [car_speed])
    return step_traffic(layout, veh, seen, 4.5, 1.8, GREEN_ALL, p, DT)


def test_a_follower_of_the_ego_brakes_as_the_acc_model_for_a_safe_cut_in(layout):
    """A cut-in 8 m ahead, 3 m/s slower: matching its speed needs 9 / 16 = 0.56 m/s^2; IDM
    (ego_follow_acc off) brakes at the car's limit, the ACC model near the CAH minus b."""
    acc = _cut_in(layout, 8.0, 7.0, 10.0, P)
    plain = _cut_in(layout, 8.0, 7.0, 10.0, P.__class__(ego_follow_acc=False))
    assert bool(acc.ego_leader[0]) and bool(plain.ego_leader[0])
    a_cah = float(idm.cah_acceleration(8.0, 10.0, 7.0, 0.0))
    np.testing.assert_allclose(a_cah, -9.0 / 16.0, rtol=1e-5)
    assert float(plain.accel[0]) < -6.0
    assert a_cah - P.idm.comfort_decel - 0.1 < float(acc.accel[0]) < a_cah


def test_a_follower_of_the_ego_still_brakes_hard_for_a_close_cut_in(layout):
    """1 m ahead and 6 m/s slower the kinematics alone need 18 m/s^2: the ACC model brakes at
    the driver's cap as IDM does."""
    acc = _cut_in(layout, 1.0, 4.0, 10.0, P)
    assert float(acc.accel[0]) <= -P.idm.max_decel + 1e-4


def test_cars_behind_cars_keep_plain_idm(layout):
    """The ACC model is only for followers of the ego: a platoon steps bitwise as before."""
    rid = route_id(SOUTH, STRAIGHT_INNER)
    veh = cars(rid, [10.0, 22.0], [12.0, 6.0])
    a, _ = run(layout, veh, 30)
    b, _ = run(layout, veh, 30, p=P.__class__(ego_follow_acc=False))
    assert np.array_equal(np.asarray(a.s), np.asarray(b.s))
    assert np.array_equal(np.asarray(a.speed), np.asarray(b.speed))


@settings(max_examples=20, deadline=None)
@given(speeds=st.lists(st.floats(0.0, 20.0), min_size=1, max_size=6), seed=st.integers(0, 999))
def test_redrawn_drivers_keep_what_is_seen_and_stay_in_the_priors(speeds, seed):
    """`redraw_hidden`: kinematics untouched; every trait inside its prior; a car is not
    assumed to want less than the speed it shows."""
    veh = cars(0, 10.0 * np.arange(len(speeds)), 0.0)
    veh = Vehicles(**{**veh.__dict__, "speed": jnp.asarray(speeds, jnp.float32)})
    out = redraw_hidden(jax.random.PRNGKey(seed), veh, P)
    for name in ("route", "s", "speed", "accel", "length", "valid", "held", "entry_gap"):
        np.testing.assert_array_equal(getattr(out, name), getattr(veh, name))
    d, lo, hi = P.drivers, *desired_speed_bounds(P.drivers)
    v, v0 = np.asarray(veh.speed), np.asarray(out.desired_speed)
    assert np.all(v0 >= np.maximum(lo, v) - 1e-5) and np.all(v0 <= np.maximum(hi, v) + 1e-5)
    for field, centre, spread in (
            ("time_headway", P.idm.time_headway, d.time_headway_spread),
            ("reaction_time", d.reaction_time, d.reaction_time_spread),
            ("brake_cap", d.brake_cap, d.brake_cap_spread)):
        x = np.asarray(getattr(out.driver, field))
        assert np.all(np.abs(x - centre) <= spread + 1e-5), field


def test_redrawn_drivers_differ_by_key_and_late_yielding_has_its_share():
    veh = cars(0, jnp.arange(4000.0), 5.0)
    a = redraw_hidden(jax.random.PRNGKey(0), veh, P)
    b = redraw_hidden(jax.random.PRNGKey(1), veh, P)
    assert not np.array_equal(a.driver.time_headway, b.driver.time_headway)
    share = float(np.mean(np.asarray(a.driver.late_yield)))
    assert abs(share - float(P.drivers.late_yield_share)) < 0.03


def test_a_free_car_shows_its_desired_speed_through_its_acceleration():
    """A moving, non-braking car's redrawn desired speed inverts the IDM's free-road law with
    its redrawn a_max: a cruising car (a = 0) wants exactly its speed, an accelerating one
    wants the v0 under which the free-road IDM gives the acceleration it shows; a braking
    or standing car keeps the prior's range."""
    speed = jnp.asarray([10.5, 9.0, 6.0, 6.0, 0.0], jnp.float32)
    accel = jnp.asarray([0.0, 0.4, 0.9, -2.0, 0.0], jnp.float32)
    veh = cars(0, 30.0 * jnp.arange(5.0), 0.0)
    veh = Vehicles(**{**veh.__dict__, "speed": speed, "accel": accel})
    out = redraw_hidden(jax.random.PRNGKey(3), veh, P)
    v0 = np.asarray(out.desired_speed)
    assert v0[0] == pytest.approx(10.5, abs=1e-4)
    d = out.driver
    free = idm.idm_acceleration(speed[1:3], out.desired_speed[1:3], idm.FREE_GAP, 0.0,
                                idm.IDMParams(max_accel=d.max_accel[1:3], delta=P.idm.delta))
    np.testing.assert_allclose(np.asarray(free), np.asarray(accel[1:3]), atol=1e-3)
    lo, hi = desired_speed_bounds(P.drivers)
    assert np.all((v0[3:] >= lo) & (v0[3:] <= hi))  # braking, standing: the prior
