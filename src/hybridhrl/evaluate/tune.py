"""Grid search of the rule thresholds on tuning seeds (disjoint from the test seeds).

As in the paper, the thresholds maximize the mean return (the env's scalar reward summed over
an episode) over a set of cases; here `episodes` cases from `TUNE_SEED`. The result is written
as a preset (`hybridhrl/configs/rule_<scenario>.json`) with the command that produced it:

    python -m hybridhrl.evaluate.tune --scenario left-turn \
        --out src/hybridhrl/configs/rule_left_turn.json

The tuned values are also the defaults of `agents.rule.RuleThresholds` (a test keeps the two
in step), so the rule works without the preset files.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys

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
    "left_turn": {"lt_time_gap": _frange(0.6, 3.0, 0.1)},
    "go_straight": {
        "gs_gap_ahead": (1.0, 3.0, 6.0, 10.0),
        "gs_gap_behind": (1.0, 3.0, 6.0, 10.0),
        "gs_behind_time": (0.0, 0.5, 1.0),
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
         grid: dict | None = None, base: RuleThresholds | None = None, progress=None):
    """Grid search maximizing the mean return.

    Returns (best RuleThresholds, best metrics, list of (point, metrics) for every point).
    """
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    params = default_params(name) if params is None else params
    grid = GRIDS[name] if grid is None else grid
    base = RuleThresholds() if base is None else base
    keys = case_keys(seed, episodes)
    results = []
    points = grid_points(grid)
    it = points if progress is None else progress(points)
    for point in it:
        m = evaluate_thresholds(env, params, keys, dataclasses.replace(base, **point))
        results.append((point, m))
    best_point, best_m = max(results, key=lambda pm: pm[1]["return"])
    return dataclasses.replace(base, **best_point), best_m, results


def write_preset(path, scenario: str, best: RuleThresholds, metrics: dict, *, episodes: int,
                 seed: int, density: float, command: str, grid: dict) -> None:
    """Write the tuned thresholds and their provenance as JSON (atomically)."""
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hybridhrl.evaluate.tune",
                                 description="Grid-search the rule thresholds on tuning seeds.")
    ap.add_argument("--scenario", required=True, choices=["left-turn", "go-straight",
                                                          "left_turn", "go_straight"])
    ap.add_argument("--episodes", type=int, default=NUM_TEST_CASES)
    ap.add_argument("--seed", type=int, default=TUNE_SEED)
    ap.add_argument("--density", type=float, default=None,
                    help="traffic density [veh/km/lane] (default: the scenario's default)")
    ap.add_argument("--out", default=None, help="write the preset JSON here")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        print(f"error: --episodes = {args.episodes} must be >= 1", file=sys.stderr)
        return 2
    from tqdm import tqdm

    name = canonical_name(args.scenario)
    over = {} if args.density is None else {"density": args.density}
    params = default_params(name, **over)
    best, m, results = tune(name, params, episodes=args.episodes, seed=args.seed,
                            progress=lambda xs: tqdm(xs, desc=f"tune {name}"))
    for point, pm in sorted(results, key=lambda r: -r[1]["return"])[:5]:
        print(point, {k: round(pm[k], 3) for k in ("return", "success", "collision",
                                                    "timeout")})
    print("best:", thresholds_dict(best))
    if args.out:
        cmd = "python -m hybridhrl.evaluate.tune " + " ".join(
            argv if argv is not None else sys.argv[1:])
        write_preset(args.out, name, best, m, episodes=args.episodes, seed=args.seed,
                     density=float(params.scene.density), command=cmd, grid=GRIDS[name])
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
