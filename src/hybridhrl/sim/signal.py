"""Traffic-signal phases: a fixed cycle NS green, NS yellow, all red, EW green, EW yellow,
all red."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from hybridhrl._checks import check_range

GREEN, YELLOW, RED = 0, 1, 2


class SignalParams(eqx.Module):
    """Phase durations [s]. The default keeps north-south green for any practical episode."""

    ns_green: float = 1e6
    ns_yellow: float = 3.0
    all_red: float = 2.0
    ew_green: float = 30.0
    ew_yellow: float = 3.0
    offset: float = 0.0  # time into the cycle at t = 0 [s]

    def __check_init__(self):
        for name in ("ns_green", "ew_green"):
            check_range("SignalParams", name, getattr(self, name), 0.0, low_open=True)
        for name in ("ns_yellow", "all_red", "ew_yellow", "offset"):
            check_range("SignalParams", name, getattr(self, name), 0.0)


def arm_signals(time, p: SignalParams):
    """Signal state of each arm at `time` [s]: int array (..., 4) of GREEN/YELLOW/RED.

    Arms are ordered south, east, north, west.
    """
    t = jnp.asarray(time, jnp.float32)
    ends = jnp.cumsum(
        jnp.stack([
            jnp.asarray(p.ns_green, jnp.float32),
            jnp.asarray(p.ns_yellow, jnp.float32),
            jnp.asarray(p.all_red, jnp.float32),
            jnp.asarray(p.ew_green, jnp.float32),
            jnp.asarray(p.ew_yellow, jnp.float32),
            jnp.asarray(p.all_red, jnp.float32),
        ], axis=-1),
        axis=-1,
    )
    phase_t = jnp.mod(t + p.offset, ends[..., -1])
    phase = jnp.sum(phase_t[..., None] >= ends, axis=-1)
    ns = jnp.where(phase == 0, GREEN, jnp.where(phase == 1, YELLOW, RED))
    ew = jnp.where(phase == 3, GREEN, jnp.where(phase == 4, YELLOW, RED))
    return jnp.stack([ns, ew, ns, ew], axis=-1).astype(jnp.int32)
