"""Sample efficiency: how soon a run first reaches 90 % of its final held-out success.

From a run's curves (`train.logs.curve_rows`): per seed, the validation success series
(`test_success`), its final value, and the first point at or above `fraction` of it, read as
the episodes finished so far (`total_episodes`) and the wall-clock since the start
(`wall_s`). A seed whose final success is 0 never learned: it has no such point. A run
without validation (the `smoke` preset) has no series: its training episodes' success would
count the rule's exploration episodes.
"""

from __future__ import annotations

from hybridhrl.report.tables import cell

FRACTION = 0.9


def _series(rows: list[dict], seed: int, column: str):
    pts = [(int(r["env_steps"]), float(r[column]), float(r.get("total_episodes") or "nan"),
            float(r.get("wall_s") or "nan"))
           for r in rows if int(r["seed"]) == seed and r.get(column) not in ("", None)]
    return sorted(pts)


def time_to_fraction(rows: list[dict], fraction: float = FRACTION) -> list[dict | None]:
    """Per seed (in seed order): {episodes, wall_s, env_steps, final} at the first point
    reaching `fraction` of the final success, or None when the seed never learned."""
    seeds = sorted({int(r["seed"]) for r in rows})
    out = []
    for seed in seeds:
        pts = _series(rows, seed, "test_success")
        if not pts or pts[-1][1] <= 0.0:
            out.append(None)
            continue
        final = pts[-1][1]
        steps, _, episodes, wall = next(p for p in pts if p[1] >= fraction * final)
        out.append({"env_steps": steps, "episodes": episodes, "wall_s": wall, "final": final})
    return out


def efficiency_cells(rows: list[dict], fraction: float = FRACTION) -> dict:
    """{'episodes': str, 'wall': str, 'reached': 'k of n', 'mean_episodes': float | None}."""
    got = time_to_fraction(rows, fraction)
    ok = [g for g in got if g is not None]
    if not any(r.get("test_success") not in ("", None) for r in rows):
        return {"episodes": "-", "wall": "-", "reached": "no validation",
                "mean_episodes": None}
    if not ok:
        return {"episodes": "-", "wall": "-", "reached": f"0 of {len(got)}",
                "mean_episodes": None}
    eps = [g["episodes"] for g in ok]
    return {"episodes": cell(eps, "step"), "wall": cell([g["wall_s"] for g in ok], "step"),
            "reached": f"{len(ok)} of {len(got)}", "mean_episodes": sum(eps) / len(eps)}
