"""Density sweep: rule success (and the other rates) against traffic density.

For each density the thresholds are re-tuned on the tuning seeds (`--tune`, the calibration
protocol) or kept at the presets, then the rule is evaluated on the test cases:

    python -m hybridhrl.evaluate.sweep --scenario left-turn --densities 30,40,50,60 --tune

Prints a table and optionally writes JSON (`--out`): a list of rows with `density`,
`thresholds` and `metrics` (the stable keys of `evaluate.metrics`).
"""

from __future__ import annotations

import argparse
import json
import sys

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
                  progress=None) -> list[dict]:
    """Rows {density, thresholds, metrics[, tuning_metrics]} for each density."""
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    keys = case_keys(seed, episodes)
    rows = []
    it = list(densities) if progress is None else progress(list(densities))
    for d in it:
        params = density_params(name, float(d))
        row = {"density": float(d)}
        if retune:
            th, tm, _ = tuning.tune(name, params, episodes=tune_episodes, seed=tune_seed)
            row["tuning_metrics"] = tm
        else:
            th = tuned_thresholds(name)
        row["thresholds"] = thresholds_dict(th)
        row["metrics"] = tuning.evaluate_thresholds(env, params, keys, th)
        rows.append(row)
    return rows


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hybridhrl.evaluate.sweep",
                                 description="Rule success against traffic density.")
    ap.add_argument("--scenario", required=True, choices=["left-turn", "go-straight",
                                                          "left_turn", "go_straight"])
    ap.add_argument("--densities", required=True, help="comma-separated [veh/km/lane]")
    ap.add_argument("--tune", action="store_true", help="re-tune the thresholds per density")
    ap.add_argument("--episodes", type=int, default=NUM_TEST_CASES)
    ap.add_argument("--seed", type=int, default=EVAL_SEED)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    try:
        densities = [float(v) for v in args.densities.split(",") if v.strip()]
    except ValueError:
        print(f"error: --densities = {args.densities!r} must be comma-separated numbers",
              file=sys.stderr)
        return 2
    if not densities or min(densities) < 0 or args.episodes < 1:
        print("error: need densities >= 0 and --episodes >= 1", file=sys.stderr)
        return 2
    from tqdm import tqdm

    rows = density_sweep(args.scenario, densities, retune=args.tune, episodes=args.episodes,
                         seed=args.seed, progress=lambda xs: tqdm(xs, desc="density"))
    print(format_sweep(rows))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"scenario": canonical_name(args.scenario), "policy": "rule",
                       "seed": args.seed, "episodes": args.episodes, "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
