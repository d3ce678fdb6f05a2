"""Intelligent Driver Model (Treiber, Hennecke, Helbing 2000) and its ACC variant, IDM blended
with the constant-acceleration heuristic (Kesting, Treiber, Helbing 2010)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from hybridhrl._checks import check_range

GAP_FLOOR = 0.1  # [m] smallest gap used in the interaction term (avoids division by zero)
FREE_GAP = 1e4  # [m] gap reported when there is no leader


class IDMParams(eqx.Module):
    """IDM constants. Fields may be arrays that broadcast with the speeds (one value per
    vehicle, see `hybridhrl.sim.drivers.driver_idm`)."""

    max_accel: float = 1.5  # a [m/s^2]
    comfort_decel: float = 2.0  # b [m/s^2]
    max_decel: float = 8.0  # physical braking limit applied after IDM [m/s^2]
    min_gap: float = 2.0  # s0 [m]
    time_headway: float = 1.5  # T [s]
    delta: float = 4.0  # acceleration exponent [-]

    def __check_init__(self):
        check_range("IDMParams", "max_accel", self.max_accel, 0.0, low_open=True)
        check_range("IDMParams", "comfort_decel", self.comfort_decel, 0.0, low_open=True)
        check_range("IDMParams", "max_decel", self.max_decel, 0.0, low_open=True)
        check_range("IDMParams", "min_gap", self.min_gap, 0.0)
        check_range("IDMParams", "time_headway", self.time_headway, 0.0)
        check_range("IDMParams", "delta", self.delta, 0.0, low_open=True)


def desired_gap(v, dv, p: IDMParams):
    """IDM desired gap s*(v, dv) [m]; `dv` = v - v_leader (positive when closing)."""
    # Times the reciprocal rather than divided: XLA turns a division by a scalar into this,
    # so per-vehicle constants give the same bits as shared (scalar) ones.
    dyn = v * p.time_headway + v * dv * (1.0 / (2.0 * jnp.sqrt(p.max_accel * p.comfort_decel)))
    return p.min_gap + jnp.maximum(dyn, 0.0)


def idm_acceleration(v, v0, gap, dv, p: IDMParams):
    """IDM acceleration [m/s^2], clipped below at -max_decel.

    Args:
      v: own speed [m/s], shape (...).
      v0: desired speed [m/s] (> 0), shape (...).
      gap: bumper-to-bumper gap to the leader [m] (FREE_GAP for none).
      dv: approach rate v - v_leader [m/s].
      p: IDM constants, scalars or per-vehicle arrays of shape (...).
    """
    free = 1.0 - (v / jnp.maximum(v0, 1e-3)) ** p.delta
    interaction = (desired_gap(v, dv, p) / jnp.maximum(gap, GAP_FLOOR)) ** 2
    acc = p.max_accel * (free - interaction)
    return jnp.maximum(acc, -p.max_decel)


def cah_acceleration(gap, v, v_lead, a_lead):
    """Constant-acceleration heuristic [m/s^2]: the deceleration that just avoids a collision
    if both cars keep their present accelerations, the leader's being `a_lead` (Kesting,
    Treiber & Helbing 2010, "Enhanced intelligent driver model to access the impact of driving
    strategies on traffic capacity", Phil. Trans. R. Soc. A 368; `a_lead` is their
    min(a_l, a)).

    When a decelerating leader stops before the gap closes (v_lead (v - v_lead) <= -2 s a_lead)
    the follower stops at the same point: v^2 a_lead / (v_lead^2 - 2 s a_lead). Otherwise it
    matches the leader's speed at zero gap: a_lead - max(v - v_lead, 0)^2 / (2 s). A leader
    that does not decelerate never "stops first" (a standing leader is the second case).
    """
    s = jnp.maximum(gap, GAP_FLOOR)
    dv = v - v_lead
    brakes = a_lead < 0.0
    stops_first = brakes & (v_lead * dv <= -2.0 * s * a_lead)
    denom = jnp.where(stops_first, v_lead * v_lead - 2.0 * s * a_lead, 1.0)  # > 0 when used
    a_stop = v * v * a_lead / denom
    a_match = a_lead - jnp.maximum(dv, 0.0) ** 2 / (2.0 * s)
    return jnp.where(stops_first, a_stop, a_match)


def acc_blend(a_idm, a_cah, comfort_decel, coolness):
    """The ACC model's acceleration [m/s^2] from IDM's and the CAH's (Kesting et al.
    2010): IDM where it asks for more (or equal) than the CAH, else mostly the CAH, eased
    towards IDM by at most `comfort_decel` (b tanh((a_IDM - a_CAH) / b)). `coolness` c in
    [0, 1]: 0 is IDM, their value 0.99 reacts to a cut-in at a safe distance near b, where
    IDM's dynamic term brakes far harder than the kinematics need."""
    eased = a_cah + comfort_decel * jnp.tanh((a_idm - a_cah) / comfort_decel)
    mixed = (1.0 - coolness) * a_idm + coolness * eased
    return jnp.where(a_idm >= a_cah, a_idm, mixed)


def equilibrium_gap(v, v0, p: IDMParams):
    """Closed-form steady-state gap for a platoon at speed `v` (dv = 0, acc = 0) [m]."""
    return (p.min_gap + v * p.time_headway) / jnp.sqrt(1.0 - (v / v0) ** p.delta)


def integrate_longitudinal(s, v, acc, dt):
    """Ballistic update of arc length and speed; speed never goes below zero.

    Returns (s_next, v_next, acc_applied): when the car would stop inside the step, it stops
    exactly and the applied acceleration is the one that brings it to rest.
    """
    v_next = v + acc * dt
    stops = v_next < 0.0
    acc_applied = jnp.where(stops, -v / dt, acc)
    ds = jnp.where(stops, 0.5 * v * dt, v * dt + 0.5 * acc * dt * dt)
    return s + ds, jnp.maximum(v_next, 0.0), acc_applied


def safe_speed(gap, v_ahead, min_gap, time_headway, decel):
    """Highest speed v >= 0 that keeps `gap` >= s0 + v T + max(v^2 - v_ahead^2, 0) / (2 b)
    [m/s]: the equilibrium gap, plus the difference of the braking distances at `decel` when
    the car ahead is slower.

    A car this far behind its leader stops behind it by s0 + v T when the leader brakes to a
    stop at `decel`, and IDM (with b = `decel`) asks for no more than b when it starts there:
    its desired gap exceeds the gap by at most sqrt(b / a). `v_ahead` may be inf (no leader:
    the equilibrium gap alone).

    Closed form: v_eq = (gap - s0) / T when the leader is at least that fast, else the root of
    v^2 / (2 b) + T v - R = 0, R = gap - s0 + v_ahead^2 / (2 b), which lies in [v_ahead, v_eq].
    """
    room = jnp.maximum(gap - min_gap, 0.0)
    v_eq = room / jnp.maximum(time_headway, 1e-3)
    r = room + v_ahead * v_ahead / (2.0 * decel)
    v_brake = decel * (jnp.sqrt(time_headway * time_headway + 2.0 * r / decel) - time_headway)
    return jnp.minimum(v_eq, jnp.maximum(v_ahead, v_brake))
