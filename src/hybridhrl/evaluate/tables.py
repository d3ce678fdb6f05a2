"""The paper's results tables (Tables I and II): layout and the paper's own numbers.

Columns: Behavior / Throttle / Steering reward (means), Step (mean), then the four outcome
rates Collision / Out of Road / Timeout / Success in percent, and ours: Forced brake (episodes
in which a background car braked harder than `hard_brake` for the ego), Safe success
(success without a forced brake) and Comfortable (episodes inside all of nuPlan's comfort
bounds, `evaluate.comfort`); the paper has no such columns ("-"). `comfort_line` spells out
the comfort metrics (each bound's rate and the mean extremes) under a table.
"""

from __future__ import annotations

COLUMNS = (
    ("behavior_reward", "Behavior Reward", "reward"),
    ("throttle_reward", "Throttle Reward", "reward"),
    ("steering_reward", "Steering Reward", "reward"),
    ("steps", "Step", "step"),
    ("collision", "Collision", "rate"),
    ("off_road", "Out of Road", "rate"),
    ("timeout", "Timeout", "rate"),
    ("success", "Success", "rate"),
    ("forced_brake", "Forced brake", "rate"),
    ("safe_success", "Safe success", "rate"),
    ("comfortable", "Comfortable", "rate"),
)

# comfort_line: (signal, label, extreme keys, unit) in nuPlan's order.
_COMFORT = (("lon_accel", "lon accel", ("min_lon_accel", "max_lon_accel"), "m/s^2"),
            ("lat_accel", "lat accel", ("max_abs_lat_accel",), "m/s^2"),
            ("yaw_rate", "yaw rate", ("max_abs_yaw_rate",), "rad/s"),
            ("yaw_accel", "yaw accel", ("max_abs_yaw_accel",), "rad/s^2"),
            ("lon_jerk", "lon jerk", ("max_abs_lon_jerk",), "m/s^3"),
            ("jerk", "jerk", ("max_abs_jerk",), "m/s^3"))

# The paper's Tables I (left turn) and II (go straight); rates as fractions.
PAPER = {
    "left_turn": {
        "Rule": dict(behavior_reward=3.64, throttle_reward=-16.50, steering_reward=0.48,
                     steps=249, collision=0.1935, off_road=0.1183, timeout=0.1720,
                     success=0.5161),
        "HybridHRL": dict(behavior_reward=82.98, throttle_reward=71.97, steering_reward=87.37,
                          steps=52, collision=0.008, off_road=0.004, timeout=0.0,
                          success=0.988),
    },
    "go_straight": {
        "Rule": dict(behavior_reward=34.33, throttle_reward=32.43, steering_reward=40.84,
                     steps=108, collision=0.196, off_road=0.0, timeout=0.012, success=0.798),
        "HybridHRL 2-layer": dict(behavior_reward=52.37, throttle_reward=47.12,
                                  steering_reward=50.26, steps=157, collision=0.116,
                                  off_road=0.037, timeout=0.0, success=0.847),
        "HybridHRL 3-layer": dict(behavior_reward=82.31, throttle_reward=76.32,
                                  steering_reward=77.53, steps=157, collision=0.042,
                                  off_road=0.002, timeout=0.0, success=0.956),
    },
}


def _cell(metrics: dict, key: str, kind: str) -> str:
    v = metrics.get(key)
    if v is None:
        return "-"
    if kind == "rate":
        return f"{100.0 * v:.1f}%"
    if kind == "step":
        return f"{v:.0f}"
    return f"{v:.2f}"


def comfort_line(metrics: dict) -> str | None:
    """'comfortable 12.4% (nuPlan bounds; within each, mean extreme): lon accel 40.0%
    [-3.10, 2.61] m/s^2 | ...' of one metrics dict; None when it has no comfort metrics."""
    if metrics.get("comfortable") is None:
        return None
    parts = []
    for signal, label, keys, unit in _COMFORT:
        ext = [f"{metrics[k]:.2f}" for k in keys]
        shown = ext[0] if len(ext) == 1 else f"[{', '.join(ext)}]"
        parts.append(f"{label} {100.0 * metrics[f'comfortable_{signal}']:.1f}% {shown} {unit}")
    return (f"comfortable {100.0 * metrics['comfortable']:.1f}% (nuPlan bounds; episodes "
            "within each, mean extreme): " + " | ".join(parts))


def table_rows(rows) -> list[list[str]]:
    """[label, cell, ...] for each (label, metrics) in `rows`."""
    return [[label] + [_cell(m, key, kind) for key, _, kind in COLUMNS] for label, m in rows]


def format_table(rows, title: str | None = None) -> str:
    """Plain-text table in the paper's layout; `rows` is a list of (label, metrics dict)."""
    header = [""] + [name for _, name, _ in COLUMNS]
    body = table_rows(rows)
    widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]
    def line(cells):
        return " | ".join(c.rjust(w) if i else c.ljust(w)
                          for i, (c, w) in enumerate(zip(cells, widths, strict=True)))
    sep = "-+-".join("-" * w for w in widths)
    out = [] if title is None else [title]
    out += [line(header), sep] + [line(r) for r in body]
    return "\n".join(out)


def with_paper(scenario: str, rows, labels=None) -> list:
    """`rows` followed by the paper's rows for `scenario` (labelled 'paper: ...')."""
    paper = PAPER[scenario]
    labels = list(paper) if labels is None else labels
    return list(rows) + [(f"paper: {k}", paper[k]) for k in labels]
