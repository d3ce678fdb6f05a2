"""Time to target: wall-clock for one seed to first reach 90 % of its final held-out success.

    python benchmarks/time_to_target.py [--out DIR] [--preset paper] [--scenario left_turn]
                                        [--agent hybrid2] [--fraction 0.9] [--png FILE] [--json]

Trains one seed with the preset (validation on the held-out cases every `eval_every` chunks,
as `hybridhrl train` does) into `--out`, or reads the run already there (a finished
`hybridhrl train --out DIR --seeds 1` folder: nothing is trained again), and reports the first
validation point at or above `fraction` of the final validation success: env steps, episodes
and wall-clock since the start of training (compilation included, the final 500-case
evaluation not). `--png` draws validation success against wall-clock with the target marked.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def train_if_missing(out: Path, preset: str, scenario: str, agent: str) -> None:
    """Train (or finish) the one-seed run in `out` unless it has finished."""
    from hybridhrl.train.config import load_preset
    from hybridhrl.train.driver import run_training

    if (out / "summary.json").is_file():
        return
    config = load_preset(preset, scenario, agent, num_seeds=1)
    run_training(config, out, resume=True, final_eval=False)


def draw(rows: list[dict], got: dict | None, fraction: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [(float(r["wall_s"]), float(r["test_success"])) for r in rows
           if r.get("test_success") not in ("", None)]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    ax.plot([p[0] / 60 for p in pts], [100 * p[1] for p in pts], marker="o", ms=3)
    if got is not None:
        ax.axhline(100 * fraction * got["final"], color="grey", ls="--", lw=1,
                   label=f"{100 * fraction:.0f} % of the final {100 * got['final']:.1f} %")
        ax.axvline(got["wall_s"] / 60, color="C3", lw=1,
                   label=f"reached after {got['wall_s'] / 60:.1f} min")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_xlabel("wall-clock since the start of training [min]")
    ax.set_ylabel("held-out success [%]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/time-to-target"))
    p.add_argument("--preset", default="paper")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--agent", default="hybrid2")
    p.add_argument("--fraction", type=float, default=0.9)
    p.add_argument("--png", type=Path, default=None)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    if not 0.0 < args.fraction <= 1.0:
        p.error(f"--fraction {args.fraction} must be in (0, 1]")
    from hybridhrl.report.efficiency import time_to_fraction
    from hybridhrl.train.logs import curve_rows

    load = os.getloadavg()[0]
    train_if_missing(args.out, args.preset, args.scenario, args.agent)
    try:
        rows = [r for r in curve_rows(args.out) if int(r["seed"]) == 0]
    except ValueError as err:
        print(f"time_to_target.py: error: {err}", file=sys.stderr)
        return 2
    got = time_to_fraction(rows, args.fraction)[0]
    result = {"run": str(args.out), "preset": args.preset, "scenario": args.scenario,
              "agent": args.agent, "fraction": args.fraction, "load_avg_at_start": load,
              "training_wall_s": max(float(r["wall_s"]) for r in rows), **(got or {})}
    if args.png:
        draw(rows, got, args.fraction, args.png)
    if args.json:
        print(json.dumps(result))
    elif got is None:
        print(f"{args.out}: the seed never learned (final held-out success 0)")
    else:
        print(f"{args.agent} on {args.scenario}, preset {args.preset}, one seed: "
              f"{100 * args.fraction:.0f} % of the final held-out success "
              f"{100 * got['final']:.1f} % first reached after {got['wall_s']:.0f} s "
              f"({got['wall_s'] / 60:.1f} min; {got['env_steps']:,} env steps, "
              f"{got['episodes']:.0f} episodes) of {result['training_wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
