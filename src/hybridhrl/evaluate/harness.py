"""Evaluate a policy on a scenario's fixed test cases; the result document of `--out`.

Result JSON (stable keys): `scenario`, `policy`, `episodes`, `seed`, `metrics` (see
`evaluate.metrics.METRIC_KEYS`), plus `density`, `env_params` (flat overrides used),
`wall_time_s` and `records` (per-episode `outcome`, `steps`, `return`, `option_share`,
`forced_brake`, `comfortable`, and the comfort extremes of `evaluate.comfort.EXTREMES`).
"""

from __future__ import annotations

import os
import time

import jax
import numpy as np

from hybridhrl._io import atomic_write_json
from hybridhrl.env.params import default_params
from hybridhrl.env.rewards import OUTCOMES
from hybridhrl.evaluate.comfort import EXTREMES, comfortable
from hybridhrl.evaluate.metrics import summarize
from hybridhrl.evaluate.policies import env_for
from hybridhrl.evaluate.rollout import case_keys, rollout
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
from hybridhrl.scenarios.base import canonical_name

RESULT_VERSION = 1
CACHE_ENV = "HYBRIDHRL_JAX_CACHE"  # a folder, or "0" to switch the compilation cache off


def enable_compilation_cache() -> str | None:
    """Turn on JAX's persistent compilation cache (a repeated `hybridhrl evaluate` then skips
    most of its compile time). Folder: $HYBRIDHRL_JAX_CACHE or ~/.cache/hybridhrl/jax."""
    where = os.environ.get(CACHE_ENV)
    if where == "0":
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    where = where or os.path.join(base, "hybridhrl", "jax")
    try:
        os.makedirs(where, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", where)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    except (OSError, AttributeError, ValueError):
        return None
    return where


def records_dict(rec) -> dict:
    """Per-episode records as JSON-ready lists."""
    steps = np.asarray(rec.steps)
    return {
        "outcome": [OUTCOMES[i] for i in np.asarray(rec.outcome).tolist()],
        "steps": steps.tolist(),
        "return": np.round(np.asarray(rec.ret), 4).tolist(),
        "option_share": np.round(np.asarray(rec.proactive_steps) / np.maximum(steps, 1),
                                 4).tolist(),
        "forced_brake": np.asarray(rec.forced_brake).astype(bool).tolist(),
        "comfortable": comfortable(rec).tolist(),
        **{name: np.round(np.asarray(getattr(rec, name), np.float64), 4).tolist()
           for name in EXTREMES},
    }


def evaluate_policy(scenario: str, policy, *, policy_name: str | None = None,
                    episodes: int = NUM_TEST_CASES, seed: int = EVAL_SEED, params=None,
                    env=None, chunk: int | None = None, progress=None) -> dict:
    """Roll `policy` out on `episodes` test cases of `seed`; returns the result document."""
    name = canonical_name(scenario)
    env = env_for(name, policy) if env is None else env
    params = default_params(name) if params is None else params
    keys = case_keys(seed, episodes)
    t0 = time.perf_counter()
    rec, _ = rollout(env, policy, params, keys, chunk=chunk, progress=progress)
    jax.block_until_ready(rec)
    wall = time.perf_counter() - t0
    return result_document(name, policy_name or getattr(policy, "name", type(policy).__name__),
                           episodes, seed, rec, params, wall)


def result_document(scenario: str, policy_name: str, episodes: int, seed: int, rec, params,
                    wall: float) -> dict:
    """The result document of `episodes` records `rec` (E,) of `seed` on `scenario`."""
    return {
        "format_version": RESULT_VERSION,
        "scenario": scenario,
        "policy": policy_name,
        "episodes": int(episodes),
        "seed": int(seed),
        "metrics": summarize(rec, float(params.dt)),
        "density": float(params.scene.density),
        "wall_time_s": round(wall, 3),
        "records": records_dict(rec),
    }


def write_result(path, doc: dict) -> None:
    """Write the result JSON atomically (temp file, fsync, rename)."""
    atomic_write_json(path, doc)
