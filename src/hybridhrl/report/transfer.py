"""Transfer to SUMO: policies evaluated in our world and in SUMO's traffic on the same test
cases, side by side, with their first SUMO failures rendered (issue 18).

    rows = transfer_rows({("left_turn", "rule"): "rule", ...}, episodes=200, cache=DIR / "sumo")
    lines = transfer_table(rows)

Needs the `sumo` extra (`hybridhrl.sumo.available()`); the report leaves the section out, and
says so, without it. A SUMO result is cached as JSON per (scenario, policy label, model,
cases), so a second report over a finished folder runs no SUMO episode.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from hybridhrl._io import atomic_write_json
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.harness import evaluate_policy
from hybridhrl.evaluate.policies import load_policy
from hybridhrl.report.figures import gif_view

KEYS = ("success", "collision", "off_road", "timeout", "forced_brake", "safe_success",
        "comfortable")
HEADERS = ("success", "collision", "off-road", "timeout", "forced brake", "safe success",
           "comfortable")


def _rate(metrics: dict, key: str) -> str:
    """'12.3 %', or '-' for a metric the result lacks (one cached before it existed)."""
    v = metrics.get(key)
    return "-" if v is None else f"{100 * v:.1f} %"


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def sumo_result(scenario: str, label: str, policy, episodes: int, model: str,
                cache: Path | None) -> dict:
    """`evaluate_sumo`'s document (without traces) for `policy` on the first `episodes`
    cases, read from `cache` when it holds the same evaluation."""
    from hybridhrl.sumo.rollout import evaluate_sumo

    path = None if cache is None else cache / f"{scenario}-{slug(label)}-{model}.json"
    if path is not None and path.is_file():
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            doc = {}
        if doc.get("episodes") == episodes and doc.get("sumo_model") == model \
                and "forced_brake" in doc.get("records", {}):
            return doc
    doc = evaluate_sumo(scenario, policy, policy_name=label, episodes=episodes, model=model)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, doc)
    return doc


def failure_cases(sumo_doc: dict, ours_doc: dict, limit: int) -> list[int]:
    """The first `limit` cases that fail in SUMO (not a safe success), those our world
    solved safely first (the failures that SUMO's traffic causes)."""
    def safe(doc, i):
        rec = doc["records"]
        return rec["outcome"][i] == "success" and not rec["forced_brake"][i]

    n = len(sumo_doc["records"]["outcome"])
    failed = [i for i in range(n) if not safe(sumo_doc, i)]
    failed.sort(key=lambda i: not safe(ours_doc, i))  # stable: keeps case order within
    return failed[:limit]


def _outcome(doc: dict, i: int) -> str:
    rec = doc["records"]
    forced = " + forced brake" if rec["forced_brake"][i] else ""
    return rec["outcome"][i].replace("_", "-") + forced


def render_failure(scenario: str, policy, case: int, path: Path, model: str,
                   outcome: str) -> Path:
    """Trace SUMO case `case` of `policy` again and render it as a GIF at `path`."""
    from hybridhrl.sumo.render import render_trace
    from hybridhrl.sumo.rollout import evaluate_sumo

    params = default_params(scenario)
    doc = evaluate_sumo(scenario, policy, cases=(case,), trace_cases=(case,), model=model)
    return render_trace(scenario, params, doc["traces"][case], path, outcome=outcome,
                        view=gif_view())


def transfer_rows(policies: dict, episodes: int, *, model: str = "krauss",
                  cache: Path | None = None, failures: int = 0,
                  figure_dir: Path | None = None) -> list[dict]:
    """For each (scenario, label) -> policy source (rule or a run folder, its seed 0): the
    metrics in our world and in SUMO on the first `episodes` test cases, and (with
    `failures` > 0 and `figure_dir`) up to that many SUMO failures rendered as GIFs.

    Returns [{scenario, label, ours, sumo, sumo_counts, failures: [(file, caption)]}]."""
    rows = []
    for (scenario, label), source in policies.items():
        policy = load_policy(source, scenario)
        ours = evaluate_policy(scenario, policy, policy_name=label, episodes=episodes)
        sumo = sumo_result(scenario, label, policy, episodes, model, cache)
        shown = []
        if failures and figure_dir is not None:
            for i in failure_cases(sumo, ours, failures):
                name = f"sumo_{slug(scenario)}_{slug(label)}_case{i}.gif"
                outcome = _outcome(sumo, i)
                path = figure_dir / name
                if not path.is_file():
                    render_failure(scenario, policy, i, path, model, outcome)
                shown.append((name, f"{scenario.replace('_', ' ')}, {label}, test case {i} in "
                                    f"SUMO ({model}): {outcome}; in our world: "
                                    f"{_outcome(ours, i)}"))
        rows.append({"scenario": scenario, "label": label, "ours": ours["metrics"],
                     "sumo": sumo["metrics"], "sumo_counts": sumo["sumo"],
                     "failures": shown})
    return rows


def transfer_table(rows: list[dict], model: str = "krauss") -> list[str]:
    """Markdown lines: one row per policy and world, then the success change per policy."""
    lines = ["| scenario | policy | world | " + " | ".join(HEADERS) + " |",
             "|---|---|---|" + "---:|" * len(HEADERS)]
    for r in rows:
        for world, m in (("ours", r["ours"]), (f"SUMO {model}", r["sumo"])):
            lines.append(f"| {r['scenario'].replace('_', ' ')} | {r['label']} | {world} | "
                         + " | ".join(_rate(m, k) for k in KEYS) + " |")
    lines.append("")
    for r in rows:
        d = 100 * (r["sumo"]["success"] - r["ours"]["success"])
        ds = 100 * (r["sumo"]["safe_success"] - r["ours"]["safe_success"])
        lines.append(f"- {r['scenario'].replace('_', ' ')}, {r['label']}: success {d:+.1f} "
                     f"points in SUMO, safe success {ds:+.1f} (SUMO teleports: "
                     f"{r['sumo_counts']['teleports']}).")
    return lines
