"""Density sweep: rule success (and the other rates) against traffic density, and the
calibration table (DESIGN.md §2: flow x tuned-rule outcomes x oracle solvability).

For each density the thresholds are re-tuned on the tuning seeds (`--tune`, the calibration
protocol) or kept at the presets, then the rule is evaluated on the test cases; with
`oracle` each row also holds the measured flow per lane and the solvability oracle's verdict
on the same test cases. From the command line:

    hybridhrl sweep --scenario left-turn --densities 5,10,15 --tune --oracle

`density_sweep` returns rows with `density`, `thresholds`, `metrics` (the stable keys of
`evaluate.metrics`) and, with `oracle`, `flow` [veh/h/lane] and `oracle` (the summary of
`evaluate.oracle.solvability`); `sweep_document` is the JSON that `--out` writes.
"""

from __future__ import annotations

from collections.abc import Callable

from hybridhrl.agents.rule import thresholds_dict, tuned_thresholds
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate import oracle as solvability_oracle
from hybridhrl.evaluate import tune as tuning
from hybridhrl.evaluate.calibration import measured_flow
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


ORACLE_KEYS = ("solvable", "solvable_safely", "switch_only_safely", "hard_share",
               "hard_solvable_safely", "best_single")


def density_sweep(scenario: str, densities, *, retune: bool = False, oracle: bool = False,
                  episodes: int = NUM_TEST_CASES, seed: int = EVAL_SEED,
                  tune_episodes: int = NUM_TEST_CASES, tune_seed: int = TUNE_SEED,
                  progress: Callable[[int], object] | None = None) -> list[dict]:
    """Rows {density, thresholds, metrics[, tuning_metrics][, flow, oracle]} for each
    density; `progress(n)` is told the rollouts done (`sweep_rollouts` in all)."""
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
        if oracle:
            row["flow"] = measured_flow(name, params)
            verdict = solvability_oracle.solvability(name, params, episodes=episodes, seed=seed,
                                                     progress=progress)
            row["oracle"] = {k: verdict[k] for k in ORACLE_KEYS}
        rows.append(row)
    return rows


def sweep_rollouts(scenario: str, num_densities: int, retune: bool,
                   oracle: bool = False) -> int:
    """How many rollouts `density_sweep` runs (its progress total)."""
    name = canonical_name(scenario)
    per = 1 + (len(tuning.grid_points(tuning.GRIDS[name])) if retune else 0)
    if oracle:
        per += solvability_oracle.oracle_rollouts(name)
    return num_densities * per


def sweep_document(scenario: str, rows: list[dict], *, episodes: int, seed: int) -> dict:
    """The JSON document of a sweep: scenario, policy, seed, episodes and the rows."""
    return {"scenario": canonical_name(scenario), "policy": "rule", "seed": int(seed),
            "episodes": int(episodes), "rows": rows}


def format_sweep(rows) -> str:
    """The rows as a plain-text table: the rule's rates (forced brakes and safe successes
    included) and, for calibration rows, the flow and the oracle's safe solvability."""
    calib = any("oracle" in r for r in rows)
    head = (f"{'density':>8} {'success':>8} {'collision':>9} {'off_road':>8} {'timeout':>8} "
            f"{'forced':>7} {'safe':>6} {'return':>8} {'steps':>6}")
    if calib:
        head += f" {'flow':>6} {'solvable':>9} {'safely':>7}"
    lines = [head]
    for r in rows:
        m = r["metrics"]
        line = (f"{r['density']:8.1f} {100 * m['success']:7.1f}% {100 * m['collision']:8.1f}% "
                f"{100 * m['off_road']:7.1f}% {100 * m['timeout']:7.1f}% "
                f"{100 * m['forced_brake']:6.1f}% {100 * m['safe_success']:5.1f}% "
                f"{m['return']:8.2f} {m['steps']:6.1f}")
        if calib and "oracle" in r:
            o = r["oracle"]
            line += (f" {r['flow']:6.0f} {100 * o['solvable']:8.1f}% "
                     f"{100 * o['solvable_safely']:6.1f}%")
        lines.append(line)
    return "\n".join(lines)
