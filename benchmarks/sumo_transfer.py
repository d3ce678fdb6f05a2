"""The transfer table: policies evaluated in our world and in SUMO traffic, side by side.

    python benchmarks/sumo_transfer.py [--episodes 500] [--model krauss|idm]
        [--policy left-turn=RUN_OR_CKPT ...]

Without --policy it evaluates the rule and the shipped smoke checkpoints
(tests/evaluate/data). Prints a Markdown table (docs/sumo.md) and the SUMO wall time per
scenario (the speed target: 500 rule episodes in under 2 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from hybridhrl.evaluate.harness import evaluate_policy
from hybridhrl.evaluate.policies import load_policy
from hybridhrl.evaluate.seeds import NUM_TEST_CASES
from hybridhrl.sumo.rollout import evaluate_sumo

DATA = Path(__file__).resolve().parent.parent / "tests" / "evaluate" / "data"
SHIPPED = [("left_turn", "2-layer (smoke ckpt)", DATA / "v1_smoke_left_turn_hybrid2.ckpt"),
           ("go_straight", "3-layer (smoke ckpt)", DATA / "v1_smoke_go_straight_hybrid3.ckpt")]
KEYS = ("success", "collision", "off_road", "timeout", "forced_brake", "safe_success")


def _pct(m: dict, k: str) -> str:
    return f"{100.0 * m[k]:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=NUM_TEST_CASES)
    ap.add_argument("--model", default="krauss", choices=("krauss", "idm"))
    ap.add_argument("--policy", action="append", default=[], metavar="SCENARIO=PATH")
    args = ap.parse_args()
    rows = [(s, "rule", "rule") for s in ("left_turn", "go_straight")]
    extra = [(s.replace("-", "_"), Path(p).name, p) for s, p in
             (x.split("=", 1) for x in args.policy)]
    rows += extra or [(s, label, str(p)) for s, label, p in SHIPPED]
    print("| scenario | policy | world | success | collision | off-road | timeout | "
          "forced brake | safe success | wall [s] |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for scenario, label, name in rows:
        policy = load_policy(name, scenario)
        for world in ("ours", f"SUMO {args.model}"):
            t0 = time.perf_counter()
            if world == "ours":
                doc = evaluate_policy(scenario, policy, episodes=args.episodes)
            else:
                doc = evaluate_sumo(scenario, policy, episodes=args.episodes, model=args.model)
            wall = time.perf_counter() - t0
            m = doc["metrics"]
            print(f"| {scenario} | {label} | {world} | "
                  + " | ".join(_pct(m, k) for k in KEYS) + f" | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
