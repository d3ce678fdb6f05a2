"""The throughput measurement: its row, the state size, and the batch split over devices."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from hybridhrl.env import IntersectionEnv
from hybridhrl.evaluate.throughput import make_rollout, measure, state_bytes_per_scene


def test_measure_reports_the_benchmark_fields():
    row = measure("go_straight", 3, 2, repeats=1)
    assert (row["scenario"], row["batch"], row["steps"], row["devices"]) == (
        "go_straight", 3, 2, 1)
    assert row["steps_per_s"] == 3 * 2 / row["seconds"]
    assert row["cpu_ms_per_step"] > 0 and row["peak_rss_mib"] > 0 and row["load_avg"] >= 0
    assert row["state_bytes_per_scene"] == state_bytes_per_scene(
        IntersectionEnv("go_straight"), IntersectionEnv("go_straight").default_params)


def test_state_bytes_are_those_of_a_reset_state():
    env = IntersectionEnv("left_turn", max_vehicles=5)
    _, state = jax.jit(env.reset)(jax.random.PRNGKey(0), env.default_params)
    want = sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(state))
    assert state_bytes_per_scene(env, env.default_params) == want


SPLIT = textwrap.dedent("""
    import jax, numpy as np
    from hybridhrl.env import IntersectionEnv
    from hybridhrl.evaluate.throughput import make_rollout
    assert jax.device_count() == 2
    env = IntersectionEnv("left_turn")
    p = env.default_params
    key = jax.random.PRNGKey(3)
    split = make_rollout(env, p, 6, 4, devices=2)(key)
    one = make_rollout(env, p, 3, 4)
    parts = one(jax.random.fold_in(key, 0)) + one(jax.random.fold_in(key, 1))
    np.testing.assert_allclose(float(split), float(parts), rtol=1e-6)
    print("ok")
""")


def test_a_batch_split_over_two_devices_runs_each_share_as_one_device_would():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    out = subprocess.run([sys.executable, "-c", SPLIT], env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_a_split_that_does_not_divide_the_batch_is_refused():
    env = IntersectionEnv("left_turn")
    with pytest.raises(ValueError, match="must divide batch"):
        make_rollout(env, env.default_params, 5, 2, devices=2)
