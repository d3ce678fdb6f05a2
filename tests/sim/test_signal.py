"""Signal phases."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.sim.signal import GREEN, RED, YELLOW, SignalParams, arm_signals


def test_default_keeps_north_south_green():
    t = jnp.linspace(0.0, 3600.0, 50)
    s = np.asarray(arm_signals(t, SignalParams()))
    assert s.shape == (50, 4)
    assert np.all(s[:, [0, 2]] == GREEN) and np.all(s[:, [1, 3]] == RED)


def test_cycle_order():
    p = SignalParams(ns_green=10.0, ns_yellow=3.0, all_red=2.0, ew_green=20.0, ew_yellow=3.0)
    at = lambda t: tuple(int(v) for v in arm_signals(jnp.float32(t), p))  # noqa: E731
    assert at(5.0) == (GREEN, RED, GREEN, RED)
    assert at(11.0) == (YELLOW, RED, YELLOW, RED)
    assert at(14.0) == (RED, RED, RED, RED)
    assert at(16.0) == (RED, GREEN, RED, GREEN)
    assert at(36.0) == (RED, YELLOW, RED, YELLOW)
    assert at(39.5) == (RED, RED, RED, RED)
    assert at(40.0 + 5.0) == (GREEN, RED, GREEN, RED)  # the cycle repeats


def test_bad_durations_raise():
    with pytest.raises(ValueError, match="SignalParams.ns_green"):
        SignalParams(ns_green=0.0)
    with pytest.raises(ValueError, match="SignalParams.all_red"):
        SignalParams(all_red=-1.0)
