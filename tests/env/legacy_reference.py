"""Reference trajectories of the world before human-like drivers (issue 14).

`tests/data/legacy_trajectories.npz` was written by this module on the code before the change
(commit f88561f, the world with instant, oracle-like background drivers). The `LEGACY_WORLD`
setting of `hybridhrl.env.params` must reproduce it bit for bit; `test_legacy_world.py` checks.

    PYTHONPATH=src python tests/env/legacy_reference.py          # (re)writes the file
    PYTHONPATH=src python tests/env/legacy_reference.py --json   # prints the trajectories

Run on today's code it writes the same file again, as long as the legacy setting holds.
"""

from __future__ import annotations

import functools
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl import IntersectionEnv
from hybridhrl.env import params as params_module

PATH = pathlib.Path(__file__).resolve().parent.parent / "data" / "legacy_trajectories.npz"
SCENARIOS = ("left_turn", "go_straight")
SEEDS = (0, 1, 2, 3, 4, 5)
STEPS = 150


# The scenario defaults when the file was written (f88561f), pinned so that a later
# recalibration of the densities does not move the reference.
SCENES = {
    "left_turn": {"density": 90.0, "min_spacing": 8.0, "entry_gap_mean": 11.0},
    "go_straight": {"ego_distance_min": 10.0, "ego_distance_max": 40.0, "ego_speed_max": 6.0,
                    "density": 50.0, "entry_gap_mean": 15.5},
}


def legacy_params(scenario: str):
    """Params of `scenario` in the legacy world (plain defaults before LEGACY_WORLD existed)."""
    legacy = getattr(params_module, "legacy_world", lambda s: SCENES[s])
    return params_module.default_params(scenario, **legacy(scenario))


def actions_for(key, steps: int = STEPS):
    """A seeded ego action sequence (steps, 2) that drives into the intersection and brakes
    now and then: throttle uniform in [-0.5, 1], steering uniform in [-0.3, 0.3]."""
    k_t, k_s = jax.random.split(key)
    throttle = jax.random.uniform(k_t, (steps,), minval=-0.5, maxval=1.0)
    steer = jax.random.uniform(k_s, (steps,), minval=-0.3, maxval=0.3)
    return jnp.stack([throttle, steer], axis=-1)


def trajectories(scenario: str, seed: int, params):
    """Reset + STEPS steps of `env.step` (no auto-reset) from PRNGKey(seed).

    Returns a dict of numpy arrays: bg_s, bg_speed, bg_valid of shape (STEPS + 1, N) and
    ego_x, ego_y of shape (STEPS + 1,), row 0 being the reset.
    """
    out = _program(scenario)(jax.random.PRNGKey(seed), params)
    return {k: np.asarray(v) for k, v in out.items()}


@functools.cache
def _program(scenario: str):
    """The jitted run of `trajectories` for `scenario`: one compile for all its seeds."""
    env = IntersectionEnv(scenario)

    def run(key, p):
        k_reset, k_act, k_steps = jax.random.split(key, 3)
        _, state = env.reset(k_reset, p)

        def body(state, xs):
            k, a = xs
            _, state, *_ = env.step(k, state, a, p)
            return state, state

        xs = (jax.random.split(k_steps, STEPS), actions_for(k_act))
        _, traj = jax.lax.scan(body, state, xs)
        traj = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), state, traj)
        return {"bg_s": traj.vehicles.s, "bg_speed": traj.vehicles.speed,
                "bg_valid": traj.vehicles.valid, "ego_x": traj.ego.x, "ego_y": traj.ego.y}

    return jax.jit(run)


def all_trajectories():
    """{f'{scenario}/{seed}/{name}': array} for every scenario and seed."""
    out = {}
    for scenario in SCENARIOS:
        params = legacy_params(scenario)
        for seed in SEEDS:
            for name, arr in trajectories(scenario, seed, params).items():
                out[f"{scenario}/{seed}/{name}"] = arr
    return out


if __name__ == "__main__" and sys.argv[1:] == ["--json"]:
    print(json.dumps({k: v.tolist() for k, v in all_trajectories().items()}))
elif __name__ == "__main__":
    PATH.parent.mkdir(parents=True, exist_ok=True)
    data = all_trajectories()
    np.savez_compressed(PATH, **data)
    print(f"wrote {PATH} ({len(data)} arrays)")
