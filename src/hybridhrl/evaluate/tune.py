"""Grid search of the rule thresholds on tuning seeds (disjoint from the test seeds).

As in the paper, the thresholds maximize the mean return (the env's scalar reward summed over
an episode) over a set of cases; here `episodes` cases from `TUNE_SEED`. The result is written
as a preset (`hybridhrl/configs/rule_<scenario>.json`) with the command that produced it
(`tune_command`), run from the command line as

    hybridhrl tune --scenario left-turn --out src/hybridhrl/configs/rule_left_turn.json

The tuned values are also the defaults of `agents.rule.RuleThresholds` (a test keeps the two
in step), so the rule works without the preset files.
"""

from __future__ import annotations

import dataclasses
import itertools
import shlex
from collections.abc import Callable

from hybridhrl._io import atomic_write_json
from hybridhrl.agents.rule import RulePolicy, RuleThresholds, thresholds_dict
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.metrics import summarize
from hybridhrl.evaluate.rollout import as_dynamic, case_keys, rollout
from hybridhrl.evaluate.seeds import NUM_TEST_CASES, TUNE_SEED
from hybridhrl.scenarios.base import canonical_name

PRESET_VERSION = 1


def _frange(lo, hi, step):
    n = int(round((hi - lo) / step))
    return tuple(round(lo + i * step, 4) for i in range(n + 1))


GRIDS = {
    "left_turn": {"lt_time_gap": _frange(0.6, 4.0, 0.2)},
    "go_straight": {
        "gs_gap_ahead": (1.0, 3.0, 6.0, 10.0),
        "gs_gap_behind": (3.0, 6.0, 10.0, 15.0),
        # Up to 3 s per m/s of closing speed: a follower reacts one reaction time (0.75-1.5 s)
        # late and the lane change takes about 2 s, both eaten by the closing speed.
        "gs_behind_time": (0.0, 0.5, 1.0, 1.5, 2.0, 3.0),
    },
}


def grid_points(grid: dict) -> list[dict]:
    """Every combination of the grid's values, as dicts field -> value."""
    names = list(grid)
    return [dict(zip(names, values, strict=True))
            for values in itertools.product(*(grid[n] for n in names))]


def evaluate_thresholds(env, params, keys, thresholds: RuleThresholds) -> dict:
    """Metrics of the rule with `thresholds` on `keys` (no recompilation between calls)."""
    policy = RulePolicy(env.config.scenario, as_dynamic(thresholds))
    rec, _ = rollout(env, policy, params, keys)
    return summarize(rec, float(params.dt))


def tune(scenario: str, params=None, *, episodes: int = NUM_TEST_CASES, seed: int = TUNE_SEED,
         grid: dict | None = None, base: RuleThresholds | None = None,
         progress: Callable[[int], object] | None = None):
    """Grid search maximizing the mean return; `progress(1)` is called after each point.

    Returns (best RuleThresholds, best metrics, list of (point, metrics) for every point).
    """
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    params = default_params(name) if params is None else params
    grid = GRIDS[name] if grid is None else grid
    base = RuleThresholds() if base is None else base
    keys = case_keys(seed, episodes)
    results = []
    for point in grid_points(grid):
        m = evaluate_thresholds(env, params, keys, dataclasses.replace(base, **point))
        results.append((point, m))
        if progress is not None:
            progress(1)
    best_point, best_m = max(results, key=lambda pm: pm[1]["return"])
    return dataclasses.replace(base, **best_point), best_m, results


def tune_command(scenario: str, *, episodes: int, seed: int, density: float, out) -> str:
    """The `hybridhrl tune` command line that writes this preset (stored in it)."""
    return shlex.join(["hybridhrl", "tune", "--scenario", canonical_name(scenario).replace(
        "_", "-"), "--episodes", str(episodes), "--seed", str(seed), "--density",
        format(float(density), ".10g"), "--out", str(out)])


def write_preset(path, scenario: str, best: RuleThresholds, metrics: dict, *, episodes: int,
                 seed: int, density: float, grid: dict, command: str | None = None) -> None:
    """Write the tuned thresholds and their provenance as JSON (atomically); `command`
    defaults to the `hybridhrl tune` line that reproduces them (`tune_command`)."""
    if command is None:
        command = tune_command(scenario, episodes=episodes, seed=seed, density=density,
                               out=path)
    doc = {
        "format_version": PRESET_VERSION,
        "scenario": canonical_name(scenario),
        "policy": "rule",
        "thresholds": thresholds_dict(best, scenario),
        "tuning": {"seed": seed, "episodes": episodes, "density": density,
                   "objective": "mean return", "grid": {k: list(v) for k, v in grid.items()},
                   "metrics": metrics},
        "command": command,
    }
    atomic_write_json(path, doc)
