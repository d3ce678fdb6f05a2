"""The paper's targets against a reproduction: met or missed, by how much, and what holds a
missed one back.

The targets (issue 16, DESIGN.md §5): the paper's success of its protagonists (2-layer on the
left turn, 3-layer and 2-layer on go straight), mean over seeds, and at most 2 % of episodes
forcing a background car into a hard brake for the two headline agents. For a missed target
the evidence is the solvability oracle (`evaluate.oracle`: can a careful driver solve these
cases safely at all?) and seed 0's own failures on the same cases, counted by kind and the
first of each kind rendered.

Everything here is pure: the reproduction hands in the per-seed metrics, the oracle's result
and seed 0's per-episode records.
"""

from __future__ import annotations

import numpy as np

from hybridhrl.evaluate.tables import PAPER
from hybridhrl.report.plan import LABELS, PAPER_ROW
from hybridhrl.report.stats import bootstrap_interval

# (scenario, method) whose success the paper's tables set as a target, in report order.
TARGETS = (("left_turn", "hybrid2"), ("go_straight", "hybrid3"), ("go_straight", "hybrid2"))
# The agents whose forced-brake rate must stay at or below FORCED_BRAKE_MAX.
FORCED_BRAKE_TARGETS = (("left_turn", "hybrid2"), ("go_straight", "hybrid3"))
FORCED_BRAKE_MAX = 0.02
# How a seed's episode falls short of a safe success, in report order.
FAILURE_KINDS = ("collision", "off_road", "timeout", "forced_brake")


def paper_success(scenario: str, method: str) -> float:
    """The paper's success rate of `method` on `scenario` (a fraction)."""
    return float(PAPER[scenario][PAPER_ROW[scenario][method]]["success"])


def verdict(values, target: float, *, at_most: bool = False) -> dict:
    """Whether the mean of per-seed `values` meets `target` (at least it; at most it with
    `at_most`): {mean, low, high, target, met, gap (how far the mean is on the wrong side, 0
    when met), inside (target within the 95 % interval)}."""
    mean, low, high = bootstrap_interval(values)
    met = mean <= target if at_most else mean >= target
    return {"mean": mean, "low": low, "high": high, "target": float(target), "met": bool(met),
            "gap": 0.0 if met else abs(mean - target), "inside": bool(low <= target <= high)}


def missed(scenario: str, method: str, per_seed: dict) -> bool:
    """Whether `method` misses one of its targets on `scenario` (per_seed: {metric: [value per
    seed]}, with success and forced_brake)."""
    if not verdict(per_seed["success"], paper_success(scenario, method))["met"]:
        return True
    return ((scenario, method) in FORCED_BRAKE_TARGETS
            and not verdict(per_seed["forced_brake"], FORCED_BRAKE_MAX, at_most=True)["met"])


def failure_kind(outcome: str, forced_brake: bool) -> str | None:
    """The kind of shortfall of one episode (FAILURE_KINDS), None for a safe success."""
    if outcome != "success":
        return outcome
    return "forced_brake" if forced_brake else None


def failures(records: dict) -> list[tuple[int, str]]:
    """[(case, kind)] of every episode of `records` (harness.records_dict) that is not a safe
    success, in case order."""
    pairs = zip(records["outcome"], records["forced_brake"], strict=True)
    kinds = [failure_kind(o, bool(f)) for o, f in pairs]
    return [(i, k) for i, k in enumerate(kinds) if k is not None]


def first_of_each_kind(fails: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """The first case of each kind of `fails`, in FAILURE_KINDS order."""
    first = {}
    for case, kind in fails:
        first.setdefault(kind, case)
    return [(first[k], k) for k in FAILURE_KINDS if k in first]


def safely_solvable(oracle: dict) -> np.ndarray:
    """bool (episodes,): the cases some oracle member solves without a forced brake."""
    mask = np.ones(int(oracle["episodes"]), dtype=bool)
    mask[list(oracle["unsolved_cases"]) + list(oracle["unsafe_cases"])] = False
    return mask


def placement(fails: list[tuple[int, str]], oracle: dict) -> dict:
    """{cases, counts: {kind: n}, oracle_solves_safely: share of the failed cases that some
    oracle member solves safely (None without failures)}."""
    mask = safely_solvable(oracle)
    cases = [c for c, _ in fails]
    counts = {k: sum(1 for _, kind in fails if kind == k) for k in FAILURE_KINDS}
    share = float(mask[cases].mean()) if cases else None
    return {"cases": len(cases), "counts": counts, "oracle_solves_safely": share}


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def verdict_line(what: str, v: dict, reference: str) -> str:
    """'- success 95.1 [92.0, 97.3] % vs the paper's 98.8 %: **missed by 3.7 points** ...'
    (`reference`: how the target is named, e.g. "the paper's 98.8 %")."""
    cell = f"{_pct(v['mean'])} [{_pct(v['low'])}, {_pct(v['high'])}] %"
    if v["met"]:
        judged = "**met**"
    else:
        judged = (f"**missed by {_pct(v['gap'])} points** (the target lies "
                  f"{'inside' if v['inside'] else 'outside'} the interval)")
    return f"- {what} {cell} vs {reference}: {judged}."


def target_section(entries: list[dict]) -> list[str]:
    """Markdown of the targets. Each entry: {scenario, method, success (per seed), forced_brake
    (per seed), oracle (evaluate.oracle.solvability result) and seed0 (placement, with
    `brakes`: evaluate.brakes.summarize_moments), both None when the targets are met, gifs
    [(file, caption)]}."""
    lines = ["## Targets", "",
             "The paper's success rates for its protagonists (mean over seeds, 95 % bootstrap "
             f"interval) and at most {_pct(FORCED_BRAKE_MAX)} % forced brakes for the two "
             "headline agents. For a missed target: can a careful driver solve these test cases "
             "safely at all (the solvability oracle: the privileged go-at-step-k family and the "
             "rule's whole threshold grid, `hybridhrl oracle`), and how seed 0's policy falls "
             "short on them, with the first case of each kind rendered.", ""]
    if not entries:
        return lines + ["No run of this plan has a target.", ""]
    for e in entries:
        scenario, method = e["scenario"], e["method"]
        lines += [f"### {scenario.replace('_', ' ').capitalize()}, {LABELS[method]}", ""]
        success = verdict(e["success"], paper_success(scenario, method))
        lines.append(verdict_line("success", success,
                                  f"the paper's {_pct(success['target'])} %"))
        if (scenario, method) in FORCED_BRAKE_TARGETS:
            forced = verdict(e["forced_brake"], FORCED_BRAKE_MAX, at_most=True)
            lines.append(verdict_line("forced brake", forced,
                                      f"at most {_pct(FORCED_BRAKE_MAX)} %"))
        oracle, seed0 = e.get("oracle"), e.get("seed0")
        if oracle is not None:
            lines.append(f"- The oracle solves {_pct(oracle['solvable_safely'])} % of the first "
                         f"{oracle['episodes']} test cases safely (its best single member, "
                         f"{oracle['best_single']['member']}, "
                         f"{_pct(oracle['best_single']['safe_success'])} %): "
                         + ("the world leaves room for the target."
                            if oracle["solvable_safely"] >= success["target"] else
                            "the world itself holds the target out of reach."))
        if seed0 is not None:
            counts = ", ".join(f"{k.replace('_', ' ')} {n}" for k, n in seed0["counts"].items()
                               if n)
            share = seed0["oracle_solves_safely"]
            lines.append(f"- Seed 0 falls short of a safe success on {seed0['cases']} of these "
                         f"cases ({counts or 'none'})"
                         + ("." if share is None else
                            f"; the oracle solves {_pct(share)} % of them safely, so "
                            + ("the shortfall is the learned policy's, not the world's."
                               if share >= 0.5 else
                               "most of them are hard for any careful driver.")))
        brakes = None if seed0 is None else seed0.get("brakes")
        if brakes and brakes["episodes"]:
            sources = ", ".join(f"{label} {_pct(share)} %"
                                for label, share in brakes["by_source"][:3])
            n = brakes["episodes"]
            lines.append(f"- Its {n} episode{'s' if n > 1 else ''} with a forced brake (failed "
                         "ones included; `evaluate.brakes`, at the first hard brake of each): "
                         f"the braking car {sources}; median "
                         f"deceleration {brakes['decel']:.1f} m/s², {brakes['time']:.1f} s into "
                         f"the episode, the ego at {brakes['ego_speed']:.1f} m/s.")
        lines.append("")
        for name, caption in e.get("gifs", []):
            lines += [f"![{caption}]({name})", "", f"*{caption}.*", ""]
    return lines
