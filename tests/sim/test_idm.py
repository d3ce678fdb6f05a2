"""IDM against its closed forms: equilibrium gap, free-road acceleration, stopping."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.sim import idm
from hybridhrl.sim.idm import IDMParams

P = IDMParams()


@pytest.mark.parametrize("v0", [8.0, 14.0])
def test_platoon_at_equilibrium_gap_does_not_accelerate(v0):
    v = jnp.linspace(0.0, 0.95 * v0, 20)
    gap = idm.equilibrium_gap(v, v0, P)
    acc = idm.idm_acceleration(v, v0, gap, jnp.zeros_like(v), P)
    np.testing.assert_allclose(acc, 0.0, atol=1e-4)
    # Closer than equilibrium brakes, farther accelerates.
    assert np.all(idm.idm_acceleration(v, v0, 0.9 * gap, 0.0, P) < 0.0)
    assert np.all(idm.idm_acceleration(v, v0, 1.1 * gap, 0.0, P) > 0.0)


def test_equilibrium_gap_at_standstill_is_min_gap():
    np.testing.assert_allclose(idm.equilibrium_gap(0.0, 10.0, P), P.min_gap, rtol=1e-6)


def test_free_road_acceleration_closed_form():
    v0 = 12.0
    v = jnp.linspace(0.0, 16.0, 33)
    acc = idm.idm_acceleration(v, v0, idm.FREE_GAP, 0.0, P)
    expected = P.max_accel * (1.0 - (v / v0) ** P.delta)
    # The interaction term (s*/FREE_GAP)^2 is below 1e-5 here.
    np.testing.assert_allclose(acc, np.maximum(expected, -P.max_decel), atol=1e-4)
    np.testing.assert_allclose(acc[0], P.max_accel, rtol=1e-5)


def test_desired_gap_never_below_min_gap():
    v = jnp.linspace(0.0, 15.0, 16)
    assert np.all(idm.desired_gap(v, -20.0, P) >= P.min_gap)


def test_acceleration_bounded_by_max_decel_even_at_zero_gap():
    acc = idm.idm_acceleration(jnp.array([10.0]), 12.0, jnp.array([0.0]), 10.0, P)
    assert np.all(np.isfinite(acc)) and np.all(acc >= -P.max_decel)


def test_integrate_longitudinal_stops_exactly_and_never_reverses():
    s, v, a = idm.integrate_longitudinal(jnp.array(5.0), jnp.array(1.0), jnp.array(-8.0), 0.5)
    assert float(v) == 0.0
    np.testing.assert_allclose(s, 5.0 + 0.5 * 1.0 * 0.5)  # stops after v * dt / 2
    np.testing.assert_allclose(a, -2.0)
    s2, v2, a2 = idm.integrate_longitudinal(jnp.array(0.0), jnp.array(10.0), jnp.array(1.0), 0.1)
    np.testing.assert_allclose([s2, v2, a2], [1.005, 10.1, 1.0], rtol=1e-6)


def test_params_reject_bad_values():
    with pytest.raises(ValueError, match="IDMParams.max_accel"):
        IDMParams(max_accel=0.0)
    with pytest.raises(ValueError, match="IDMParams.time_headway"):
        IDMParams(time_headway=-1.0)


def test_per_vehicle_constants_keep_the_closed_form_equilibrium():
    """Arrays of T, s0, a, b (one per vehicle) broadcast like scalars."""
    n = 40
    k = jnp.arange(n) / (n - 1)
    p = IDMParams(max_accel=1.0 + 0.5 * k, comfort_decel=1.5 + 0.5 * k[::-1],
                  min_gap=1.5 + k, time_headway=1.0 + 0.8 * k)
    v0 = 8.0 + 6.0 * k
    v = 0.9 * v0 * k
    gap = idm.equilibrium_gap(v, v0, p)
    np.testing.assert_allclose(idm.idm_acceleration(v, v0, gap, jnp.zeros(n), p), 0.0,
                               atol=1e-4)
    # Each vehicle's own constants are used: vehicle i alone gives the same answer.
    for i in (0, n // 2, n - 1):
        pi = IDMParams(max_accel=float(p.max_accel[i]), comfort_decel=float(p.comfort_decel[i]),
                       min_gap=float(p.min_gap[i]), time_headway=float(p.time_headway[i]))
        np.testing.assert_allclose(
            idm.idm_acceleration(v[i], v0[i], 0.8 * gap[i], 1.0, pi),
            idm.idm_acceleration(v, v0, 0.8 * gap, jnp.ones(n), p)[i], rtol=1e-5)


@pytest.mark.parametrize("v_ahead", [0.0, 3.0, 8.0, 20.0, float("inf")])
def test_safe_speed_closed_form(v_ahead):
    """safe_speed is the largest v with gap >= s0 + v T + max(v^2 - v_ahead^2, 0) / (2 b),
    and IDM starting there (below its desired speed) asks for no more than b."""
    s0, t, b, a = 2.0, 1.4, 1.75, 1.25
    gap = jnp.linspace(0.0, 80.0, 81)
    v = idm.safe_speed(gap, v_ahead, s0, t, b)

    def need(v):
        brake = np.maximum(v**2 - min(v_ahead, 1e9) ** 2, 0.0) / (2.0 * b)
        return s0 + v * t + brake

    v = np.asarray(v)
    room = np.asarray(gap) >= s0
    np.testing.assert_allclose(need(v)[room], np.asarray(gap)[room], rtol=1e-4, atol=1e-4)
    assert np.all(v[~room] == 0.0) and np.all(v >= 0.0)
    assert np.all(need(v + 0.05)[room] > np.asarray(gap)[room])
    p = IDMParams(max_accel=a, comfort_decel=b, min_gap=s0, time_headway=t)
    lead = min(v_ahead, 30.0)
    acc = idm.idm_acceleration(jnp.asarray(v), 30.0, gap, jnp.asarray(v) - lead, p)
    assert np.all(np.asarray(acc)[room & (v > 0.0) & (v <= 30.0)] >= -b - 1e-3)


def test_cah_matches_the_leader_speed_at_zero_gap():
    """A leader at constant speed: a = -(v - v_l)^2 / (2 s), the constant deceleration that
    reaches the leader's speed exactly as the gap closes; a slower follower needs nothing."""
    gap, v, v_l = 10.0, 12.0, 8.0
    a = float(idm.cah_acceleration(jnp.float32(gap), jnp.float32(v), jnp.float32(v_l), 0.0))
    np.testing.assert_allclose(a, -16.0 / 20.0, rtol=1e-6)
    # Check by integrating: both at constant accelerations, the gap's minimum is 0 at v = v_l.
    t = (v - v_l) / -a
    closed = (v * t + 0.5 * a * t * t) - v_l * t
    np.testing.assert_allclose(closed, gap, rtol=1e-5)
    assert float(idm.cah_acceleration(10.0, 8.0, 12.0, 0.0)) == 0.0
    # An accelerating leader: its (capped) acceleration is added.
    np.testing.assert_allclose(float(idm.cah_acceleration(10.0, 12.0, 8.0, 1.0)), 0.2, rtol=1e-5)


def test_cah_stops_behind_a_leader_that_stops_first():
    """A braking leader that stops before the follower catches up: the follower stops at the
    same point, a = v^2 a_l / (v_l^2 - 2 s a_l) (both stopping distances meet)."""
    gap, v, v_l, a_l = 20.0, 10.0, 8.0, -4.0
    assert v_l * (v - v_l) <= -2.0 * gap * a_l  # 16 <= 160: the leader stops first
    a = float(idm.cah_acceleration(gap, v, v_l, a_l))
    np.testing.assert_allclose(a, 100.0 * a_l / (64.0 + 160.0), rtol=1e-6)
    np.testing.assert_allclose(v * v / (-2.0 * a), gap + v_l * v_l / (-2.0 * a_l), rtol=1e-5)


def test_acc_blend_is_idm_when_idm_is_milder_and_eases_towards_the_cah_otherwise():
    b, c = 1.75, 0.99
    assert float(idm.acc_blend(-1.0, -3.0, b, c)) == -1.0
    # IDM far harsher than the CAH: about the CAH minus b (tanh saturates).
    a = float(idm.acc_blend(-8.0, -0.5, b, c))
    expected = 0.01 * -8.0 + 0.99 * (-0.5 + b * np.tanh(-7.5 / b))
    np.testing.assert_allclose(a, expected, rtol=1e-6)
    assert -0.5 - b - 0.1 < a < -0.5
    # Coolness 0 is IDM.
    assert float(idm.acc_blend(-8.0, -0.5, b, 0.0)) == -8.0
    # Continuous where the two meet.
    np.testing.assert_allclose(float(idm.acc_blend(-2.0, -2.0 + 1e-4, b, c)), -2.0, atol=1e-3)
