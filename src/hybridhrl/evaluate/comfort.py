"""Comfort of an episode from the ego's trajectory: nuPlan's `ego_is_comfortable`.

An episode is comfortable when every one of six filtered signals stays strictly inside its
bound at every step (`BOUNDS`, nuPlan's defaults): longitudinal acceleration in
(-4.05, 2.40) m/s^2, |lateral acceleration| < 4.89 m/s^2, |yaw rate| < 0.95 rad/s, |yaw
acceleration| < 1.93 rad/s^2, |longitudinal jerk| < 4.13 m/s^3 and |jerk| < 8.37 m/s^3.

Samples: the ego state after each of the episode's n steps (the start state is left out:
its acceleration and yaw rate are the scene's at-rest zeros, nothing the policy did); steps
after the end (frozen) do not count. Per sample: the longitudinal acceleration `accel` (the
bicycle model's dv/dt over the step), the lateral acceleration `speed * yaw_rate` (the
kinematic bicycle's centripetal acceleration, the quantity the env's `jerk_lat`
differentiates) and the heading. The signals, filtered as nuPlan's state extractors do with
Savitzky-Golay filters (window, polynomial order, derivative order; nuPlan's 10 Hz is our
dt = 0.1 s, so the windows span the same time):

- longitudinal and lateral acceleration: the samples smoothed, (8, 2, 0);
- yaw rate and yaw acceleration: derivatives 1 and 2 of the unwrapped heading, (5, 2, 1)
  and (5, 3, 2);
- longitudinal jerk: derivative of the smoothed longitudinal acceleration, (15, 2, 1);
- jerk: derivative of the smoothed magnitude |(lon, lat)| of the acceleration, (15, 2, 1)
  (nuPlan differentiates the acceleration's magnitude, not the jerk vector's).

Edges as scipy's `savgol_filter(mode="interp")`, which nuPlan uses: the first and last
window // 2 samples take the polynomial fitted to the first and last `window` samples; an
even window's inner samples are, as in scipy, the fit half a sample ahead (so where the edge
fits take over, a smoothed ramp steps by half a sample's change, which the jerk filters see:
a 0.8 m/s^3 ramp reads up to about 0.9 m/s^3 near an episode's ends). An episode
shorter than a window uses a window of its length (nuPlan: `min(window, len)`), and a
polynomial order of at most length - 1 (nuPlan would refuse; a derivative above that order
is 0). The coefficients are least-squares fits computed here with numpy (no scipy); the
filter runs in JAX on fixed-length (T,) arrays with the episode's length traced, so it is
part of the compiled rollout.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

# nuPlan's ego_is_comfortable bounds: (low, high), inside means low < value < high.
BOUNDS = {
    "lon_accel": (-4.05, 2.40),  # [m/s^2]
    "lat_accel": (-4.89, 4.89),  # [m/s^2]
    "yaw_rate": (-0.95, 0.95),  # [rad/s]
    "yaw_accel": (-1.93, 1.93),  # [rad/s^2]
    "lon_jerk": (-4.13, 4.13),  # [m/s^3]
    "jerk": (-8.37, 8.37),  # [m/s^3]
}
SIGNALS = tuple(BOUNDS)

# Savitzky-Golay (window, polynomial order, derivative order) of each filter (nuPlan's).
ACCEL_FILTER = (8, 2, 0)
YAW_RATE_FILTER = (5, 2, 1)
YAW_ACCEL_FILTER = (5, 3, 2)
JERK_FILTER = (15, 2, 1)

# The per-episode extremes (EpisodeRecord fields) and their units.
EXTREMES = {
    "min_lon_accel": "m/s^2",  # most negative longitudinal acceleration (hardest braking)
    "max_lon_accel": "m/s^2",
    "max_abs_lat_accel": "m/s^2",
    "max_abs_yaw_rate": "rad/s",
    "max_abs_yaw_accel": "rad/s^2",
    "max_abs_lon_jerk": "m/s^3",
    "max_abs_jerk": "m/s^3",
}


class Extremes(NamedTuple):
    """Per-episode extremes of the filtered signals (each of the batch shape)."""

    min_lon_accel: jnp.ndarray  # [m/s^2]
    max_lon_accel: jnp.ndarray  # [m/s^2]
    max_abs_lat_accel: jnp.ndarray  # [m/s^2]
    max_abs_yaw_rate: jnp.ndarray  # [rad/s]
    max_abs_yaw_accel: jnp.ndarray  # [rad/s^2]
    max_abs_lon_jerk: jnp.ndarray  # [m/s^3]
    max_abs_jerk: jnp.ndarray  # [m/s^3]


def fit_coefficients(length: int, order: int, deriv: int, pos: float) -> np.ndarray:
    """(length,) weights that, dotted with `length` equally spaced samples (spacing 1), give
    the `deriv`-th derivative at position `pos` (0 = first sample) of the least-squares
    polynomial of degree `order` through them; zeros when deriv > order."""
    if deriv > order:
        return np.zeros(length)
    t = np.arange(length, dtype=np.float64) - pos
    design = t[:, None] ** np.arange(order + 1)  # (length, order + 1)
    return math.factorial(deriv) * np.linalg.pinv(design)[deriv]


def savgol_table(window: int, order: int, deriv: int) -> np.ndarray:
    """(window + 1, window + 1, window) float32: entry [m, r, :m] are the weights of a
    window of m samples evaluated at integer position r < m, entry [m, window, :m] those at
    the window's centre (m - 1) / 2; the polynomial order is min(order, m - 1)."""
    if not 0 <= order < window or deriv < 0:
        raise ValueError(f"savgol: need 0 <= order < window, deriv >= 0; got window "
                         f"{window}, order {order}, deriv {deriv}")
    table = np.zeros((window + 1, window + 1, window))
    for m in range(1, window + 1):
        q = min(order, m - 1)
        for r in range(m):
            table[m, r, :m] = fit_coefficients(m, q, deriv, r)
        table[m, window, :m] = fit_coefficients(m, q, deriv, (m - 1) / 2)
    return table.astype(np.float32)


def savgol(x, n, window: int, order: int, deriv: int = 0, delta=1.0):
    """Savitzky-Golay filter of the first n samples of x (T,), edges as scipy's 'interp'
    mode (see the module docstring); samples from n on are ignored and their outputs
    mean nothing. `delta` is the sample spacing (derivatives are per unit of it)."""
    table = jnp.asarray(savgol_table(window, order, deriv))
    size = x.shape[-1]
    i = jnp.arange(size)
    n = jnp.asarray(n, jnp.int32)
    m = jnp.clip(n, 1, window)  # the window used: min(window, n)
    half = m // 2
    left, right = i < half, i >= n - half
    start = jnp.where(left, 0, jnp.where(right, n - m, i - (m - 1) // 2))  # (T,)
    row = jnp.clip(jnp.where(left, i, jnp.where(right, i - (n - m), window)), 0, window)
    idx = jnp.clip(start[:, None] + jnp.arange(window), 0, size - 1)  # (T, window)
    xs = jnp.where(i < n, x, 0.0)[idx]
    return jnp.sum(table[m, row] * xs, axis=-1) / jnp.asarray(delta) ** deriv


def unwrap(heading):
    """Headings (T,) [rad] made continuous: each step's change taken within (-pi, pi]."""
    two_pi = 2.0 * jnp.pi
    turns = jnp.round(jnp.diff(heading) / two_pi)
    return heading - two_pi * jnp.concatenate([jnp.zeros(1, heading.dtype),
                                               jnp.cumsum(turns)])


def comfort_sample(ego):
    """(..., 3) what comfort needs of ego states (...): longitudinal acceleration [m/s^2],
    lateral acceleration speed * yaw_rate [m/s^2], heading [rad]."""
    return jnp.stack([ego.accel, ego.speed * ego.yaw_rate, ego.heading], axis=-1)


def filtered_signals(samples, n, dt) -> dict:
    """The six filtered signals (each (T,)) of one episode: `samples` (T, 3) of
    `comfort_sample`, the first n of them the episode's; `dt` the step [s]."""
    lon = savgol(samples[:, 0], n, *ACCEL_FILTER)
    lat = savgol(samples[:, 1], n, *ACCEL_FILTER)
    mag = savgol(jnp.hypot(samples[:, 0], samples[:, 1]), n, *ACCEL_FILTER)
    psi = unwrap(samples[:, 2])
    return {
        "lon_accel": lon,
        "lat_accel": lat,
        "yaw_rate": savgol(psi, n, *YAW_RATE_FILTER, delta=dt),
        "yaw_accel": savgol(psi, n, *YAW_ACCEL_FILTER, delta=dt),
        "lon_jerk": savgol(lon, n, *JERK_FILTER, delta=dt),
        "jerk": savgol(mag, n, *JERK_FILTER, delta=dt),
    }


def episode_extremes(samples, alive, dt) -> Extremes:
    """Extremes of one episode's filtered signals over its alive steps: `samples` (T, 3)
    (`comfort_sample` of each step's state), `alive` (T,) bool, a prefix (the episode had
    not ended before the step), `dt` [s]."""
    n = jnp.sum(alive.astype(jnp.int32))
    sig = filtered_signals(samples, n, dt)
    live = jnp.arange(alive.shape[0]) < n

    def top(v):
        return jnp.max(jnp.where(live, v, -jnp.inf))

    return Extremes(
        min_lon_accel=-top(-sig["lon_accel"]), max_lon_accel=top(sig["lon_accel"]),
        max_abs_lat_accel=top(jnp.abs(sig["lat_accel"])),
        max_abs_yaw_rate=top(jnp.abs(sig["yaw_rate"])),
        max_abs_yaw_accel=top(jnp.abs(sig["yaw_accel"])),
        max_abs_lon_jerk=top(jnp.abs(sig["lon_jerk"])), max_abs_jerk=top(jnp.abs(sig["jerk"])))


def within_bounds(rec) -> dict:
    """{signal: bool array (E,)}: whether each episode's extremes (fields of `EXTREMES` on
    `rec`, an EpisodeRecord) stayed strictly inside `BOUNDS`; numpy."""
    get = lambda name: np.asarray(getattr(rec, name), np.float64)  # noqa: E731
    inside = {"lon_accel": (get("min_lon_accel") > BOUNDS["lon_accel"][0])
              & (get("max_lon_accel") < BOUNDS["lon_accel"][1])}
    for signal in SIGNALS[1:]:
        inside[signal] = get(f"max_abs_{signal}") < BOUNDS[signal][1]
    return inside


def comfortable(rec) -> np.ndarray:
    """bool (E,): every signal of the episode inside its bound (nuPlan's ego_is_comfortable)."""
    return np.logical_and.reduce(list(within_bounds(rec).values()))
