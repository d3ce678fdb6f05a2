"""The throughput measurement: its row and the state size."""

from __future__ import annotations

import jax
import numpy as np

from hybridhrl.env import IntersectionEnv
from hybridhrl.evaluate.throughput import measure, state_bytes_per_scene


def test_measure_reports_the_benchmark_fields():
    row = measure("go_straight", 3, 2, repeats=1)
    assert (row["scenario"], row["batch"], row["steps"]) == ("go_straight", 3, 2)
    assert row["steps_per_s"] == 3 * 2 / row["seconds"]
    assert row["cpu_ms_per_step"] > 0 and row["peak_rss_mib"] > 0 and row["load_avg"] >= 0
    assert row["state_bytes_per_scene"] == state_bytes_per_scene(
        IntersectionEnv("go_straight"), IntersectionEnv("go_straight").default_params)


def test_state_bytes_are_those_of_a_reset_state():
    env = IntersectionEnv("left_turn", max_vehicles=5)
    _, state = jax.jit(env.reset)(jax.random.PRNGKey(0), env.default_params)
    want = sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(state))
    assert state_bytes_per_scene(env, env.default_params) == want
