"""Density sweep: rule success (and the other rates) against traffic density.

For each density the thresholds are re-tuned on the tuning seeds (`--tune`, the calibration
protocol) or kept at the presets, then the rule is evaluated on the test cases. From the
command line:

    hybridhrl sweep --scenario left-turn --densities 30,40,50,60 --tune

`density_sweep` returns rows with `density`, `thresholds` and `metrics` (the stable keys of
`evaluate.metrics`); `sweep_document` is the JSON that `--out` writes.
"""

from __future__ import annotations

from collections.abc import Callable

from hybridhrl.agents.rule import thresholds_dict, tuned_thresholds
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate import tune as tuning
from hybridhrl.evaluate.rollout import case_keys
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES, TUNE_SEED
from hybridhrl.scenarios.base import canonical_name


def density_params(scenario: str, density: float, **overrides):
    """Default params of `scenario` at `density` [veh/km/lane], with the re-entry spacing tied
    to it (`entry_gap_mean` = 1000 / density - vehicle length, at least `entry_gap_min` + 1 m),
    so that the flow keeps the density it starts with instead of relaxing to the default."""
    base = default_params(scenario, **overrides)
    gap = max(1000.0 / max(float(density), 1e-3) - float(base.scene.vehicle_length),
              float(base.traffic.entry_gap_min) + 1.0)
    return default_params(scenario, **{**overrides, "density": float(density),
                                       "entry_gap_mean": gap})


def density_sweep(scenario: str, densities, *, retune: bool = False,
                  episodes: int = NUM_TEST_CASES, seed: int = EVAL_SEED,
                  tune_episodes: int = NUM_TEST_CASES, tune_seed: int = TUNE_SEED,
                  progress: Callable[[int], object] | None = None) -> list[dict]:
    """Rows {density, thresholds, metrics[, tuning_metrics]} for each density; `progress(1)`
    is called after each rollout over a case set (`sweep_rollouts` of them in all)."""
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    keys = case_keys(seed, episodes)
    rows = []
    for d in densities:
        params = density_params(name, float(d))
        row = {"density": float(d)}
        if retune:
            th, tm, _ = tuning.tune(name, params, episodes=tune_episodes, seed=tune_seed,
                                    progress=progress)
            row["tuning_metrics"] = tm
        else:
            th = tuned_thresholds(name)
        row["thresholds"] = thresholds_dict(th)
        row["metrics"] = tuning.evaluate_thresholds(env, params, keys, th)
        if progress is not None:
            progress(1)
        rows.append(row)
    return rows


def sweep_rollouts(scenario: str, num_densities: int, retune: bool) -> int:
    """How many rollouts `density_sweep` runs (its progress total)."""
    per = 1 + (len(tuning.grid_points(tuning.GRIDS[canonical_name(scenario)])) if retune else 0)
    return num_densities * per


def sweep_document(scenario: str, rows: list[dict], *, episodes: int, seed: int) -> dict:
    """The JSON document of a sweep: scenario, policy, seed, episodes and the rows."""
    return {"scenario": canonical_name(scenario), "policy": "rule", "seed": int(seed),
            "episodes": int(episodes), "rows": rows}


def format_sweep(rows) -> str:
    head = f"{'density':>8} {'success':>8} {'collision':>9} {'off_road':>8} {'timeout':>8} " \
           f"{'return':>8} {'steps':>6}"
    lines = [head]
    for r in rows:
        m = r["metrics"]
        lines.append(f"{r['density']:8.1f} {100 * m['success']:7.1f}% {100 * m['collision']:8.1f}%"
                     f" {100 * m['off_road']:7.1f}% {100 * m['timeout']:7.1f}% "
                     f"{m['return']:8.2f} {m['steps']:6.1f}")
    return "\n".join(lines)
