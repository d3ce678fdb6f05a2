"""Tables I and II of the paper with our rows beside them, in Markdown.

Our learned rows are the mean over seeds with the 95 % bootstrap interval (each seed's single
shipped policy, the paper's setting); the rule is deterministic. Columns are the paper's
(evaluate.tables.COLUMNS) plus forced brake, safe success and comfortable (inside nuPlan's
comfort bounds), which the paper does not have; a run evaluated before the comfort metric
existed shows "-" there.
"""

from __future__ import annotations

from hybridhrl.evaluate.tables import COLUMNS, PAPER
from hybridhrl.report.plan import LABELS, PAPER_ROW, headline_method
from hybridhrl.report.stats import bootstrap_interval, interquartile_mean, probability_better

TITLES = {"left_turn": "Table I: left turn", "go_straight": "Table II: go straight"}


def _scale(kind: str) -> float:
    return 100.0 if kind == "rate" else 1.0


def _fmt(kind: str) -> str:
    return {"rate": "{:.1f}", "step": "{:.0f}"}.get(kind, "{:.2f}")


def cell(values, kind: str) -> str:
    """'mean [low, high]' of per-seed `values` (a single value alone); '-' when missing."""
    if values is None or len(values) == 0:
        return "-"
    f, k = _fmt(kind), _scale(kind)
    m, lo, hi = bootstrap_interval(values)
    if len(values) == 1:
        return f.format(k * m)
    return f"{f.format(k * m)} [{f.format(k * lo)}, {f.format(k * hi)}]"


def scenario_table(scenario: str, results: dict) -> str:
    """Markdown table of `results` (method -> {metric: per-seed list}) and the paper's rows."""
    head = ["method", "seeds"] + [name + (" [%]" if kind == "rate" else "")
                                  for _, name, kind in COLUMNS]
    lines = [f"**{TITLES[scenario]}** (mean over seeds [95 % bootstrap interval])", "",
             "| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for method, per_seed in results.items():
        n = len(per_seed.get("success", []))
        cells = [cell(per_seed.get(key), kind) for key, _, kind in COLUMNS]
        lines.append("| " + " | ".join([LABELS[method], str(n)] + cells) + " |")
    for label, m in PAPER[scenario].items():
        cells = [cell(None if m.get(key) is None else [m[key]], kind)
                 for key, _, kind in COLUMNS]
        lines.append("| " + " | ".join([f"paper: {label}", "-"] + cells) + " |")
    return "\n".join(lines)


def comparisons(scenario: str, results: dict) -> list[str]:
    """One line per ordering the paper claims, with ours: HybridHRL above the rule (and the
    3-layer above the 2-layer on go straight); success rates, P(A > B) over seed pairs."""
    paper = PAPER[scenario]
    rows = PAPER_ROW[scenario]
    pairs = [("hybrid2", "rule")]
    if scenario == "go_straight":
        pairs += [("hybrid3", "rule"), ("hybrid3", "hybrid2")]
    out = []
    for a, b in pairs:
        if a not in results or b not in results:
            continue
        pa, pb = paper[rows[a]]["success"], paper[rows[b]]["success"]
        sa, sb = results[a]["success"], results[b]["success"]
        ma, mb = sum(sa) / len(sa), sum(sb) / len(sb)
        p = probability_better(sa, sb)
        agrees = (ma > mb) == (pa > pb)
        out.append(
            f"- {LABELS[a]} vs {LABELS[b]}: paper {100 * pa:.1f} vs {100 * pb:.1f} % success; "
            f"ours {100 * ma:.1f} vs {100 * mb:.1f} % (P({a} > {b}) over seed pairs = {p:.2f}, "
            f"IQM of {a} {100 * interquartile_mean(sa):.1f} %): "
            + ("the ordering **agrees**." if agrees else "the ordering **differs**."))
    return out


def beats_baselines(scenario: str, results: dict) -> list[str]:
    """P(HybridHRL > baseline) in success over seed pairs, for every baseline present."""
    best = headline_method(scenario, results)
    if best is None:
        return []
    out = []
    for other in results:
        if other == best:
            continue
        p = probability_better(results[best]["success"], results[other]["success"])
        out.append(f"P({LABELS[best]} > {LABELS[other]}) = {p:.2f}")
    return ["- " + "; ".join(out) + "."] if out else []


def world_table(world: dict) -> list[str]:
    """Markdown of every default parameter of the world (`world`: {scenario: {path: value}},
    the reproduction's manifest), one column per scenario, folded in a <details> block; a
    parameter a scenario lacks shows '-'."""
    scenarios = list(world)
    paths = list(dict.fromkeys(p for s in scenarios for p in world[s]))
    head = "| parameter | " + " | ".join(s.replace("_", " ") for s in scenarios) + " |"
    lines = ["<details><summary>The world's parameters (every default of "
             "<code>default_params</code>)</summary>", "", head,
             "|---|" + "---:|" * len(scenarios)]
    for p in paths:
        cells = ["-" if p not in world[s] else f"{world[s][p]:g}" for s in scenarios]
        lines.append(f"| `{p.lstrip('.')}` | " + " | ".join(cells) + " |")
    return lines + ["", "</details>"]
