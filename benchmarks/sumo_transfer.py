"""The transfer table: policies evaluated in our world and in SUMO traffic, side by side.

    python benchmarks/sumo_transfer.py [--episodes 500] [--model krauss|idm]
        [--policy left-turn=RUN_OR_CKPT ...] [--render N --out DIR]

Without --policy it evaluates the rule and the shipped smoke checkpoints
(tests/evaluate/data). Prints a Markdown table (docs/sumo.md; the code is the reproduction
report's, `hybridhrl.report.transfer`) and the wall time; with --render, each policy's first
N SUMO failures as GIFs in --out.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from hybridhrl.evaluate.seeds import NUM_TEST_CASES
from hybridhrl.report.transfer import transfer_rows, transfer_table

DATA = Path(__file__).resolve().parent.parent / "tests" / "evaluate" / "data"
SHIPPED = [("left_turn", "2-layer (smoke ckpt)", DATA / "v1_smoke_left_turn_hybrid2.ckpt"),
           ("go_straight", "3-layer (smoke ckpt)", DATA / "v1_smoke_go_straight_hybrid3.ckpt")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=NUM_TEST_CASES)
    ap.add_argument("--model", default="krauss", choices=("krauss", "idm"))
    ap.add_argument("--policy", action="append", default=[], metavar="SCENARIO=PATH")
    ap.add_argument("--render", type=int, default=0, metavar="N",
                    help="render each policy's first N SUMO failures (needs --out)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR")
    args = ap.parse_args()
    if args.render and args.out is None:
        ap.error("--render needs --out")
    policies = {(s, "rule"): "rule" for s in ("left_turn", "go_straight")}
    extra = {(s.replace("-", "_"), Path(p).name): p for s, p in
             (x.split("=", 1) for x in args.policy)}
    policies.update(extra or {(s, label): str(p) for s, label, p in SHIPPED})
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = transfer_rows(policies, args.episodes, model=args.model, failures=args.render,
                         figure_dir=args.out)
    print("\n".join(transfer_table(rows, args.model)))
    for r in rows:
        for name, caption in r["failures"]:
            print(f"{args.out / name}: {caption}")
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
