"""The report's figures (matplotlib, PNG, headless) from training curves.

A run's curves are `curves.csv` rows (`train.logs.curve_rows`): one row per chunk and seed,
training columns every chunk (`success`, `r_behavior`, ...) and held-out validation columns
(`test_*`) every `eval_every` chunks; a run without validation (the `smoke` preset) shows the
training episodes' rates instead, labelled so. Each figure draws the mean over seeds as a
line and the range over seeds as a band, against env steps per seed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# Figure name -> what it shows (the paper's labels where it has the figure).
FIGURES = {
    "fig_lt_succ": "left turn, 2-layer: held-out success / collision / timeout during training",
    "fig_lt_reward": "left turn, 2-layer: per-layer rewards, training (exploring) vs held-out",
    "fig_comparison": "go straight: held-out success of DDQN, no heuristic, 2-layer, 3-layer",
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def seed_curves(rows: list[dict], column: str):
    """(env_steps (T,), values (S, T)) of `column` over the rows where every seed has it;
    None when no row has it."""
    by_step: dict[int, dict[int, float]] = {}
    seeds = set()
    for r in rows:
        seeds.add(int(r["seed"]))
        v = r.get(column, "")
        if v not in ("", None):
            by_step.setdefault(int(r["env_steps"]), {})[int(r["seed"])] = float(v)
    steps = sorted(s for s, vals in by_step.items() if len(vals) == len(seeds))
    if not steps:
        return None
    order = sorted(seeds)
    values = np.array([[by_step[s][k] for s in steps] for k in order])
    return np.array(steps), values


def _band(ax, rows, column, label, scale=1.0):
    got = seed_curves(rows, column)
    if got is None and column.startswith("test_"):
        # No held-out evaluations in this run (eval_every 0): the training episodes' rate.
        train_column = {"test_success": "success", "test_collision": "collision",
                        "test_timeout": "timeout"}.get(column)
        got = None if train_column is None else seed_curves(rows, train_column)
        label = f"{label} (training episodes)"
    if got is None:
        return False
    x, v = got
    v = scale * v
    line, = ax.plot(x, v.mean(axis=0), label=label)
    if v.shape[0] > 1:
        ax.fill_between(x, v.min(axis=0), v.max(axis=0), color=line.get_color(), alpha=0.2)
    return True


def curves_figure(path, series, *, title: str, ylabel: str, scale: float = 1.0) -> Path:
    """A line-with-band figure of `series`: list of (rows, column, label). Writes `path`."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    drawn = [_band(ax, rows, col, label, scale) for rows, col, label in series]
    if not any(drawn):
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    ax.set_title(title)
    ax.set_xlabel("env steps per seed")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if any(drawn):
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def rates_figure(path, rows, title: str) -> Path:
    """Held-out success, collision and timeout rates [%] during training (`fig_lt_succ`)."""
    return curves_figure(path, [(rows, f"test_{k}", k.replace("_", " ")) for k in
                                ("success", "collision", "timeout", "forced_brake")],
                         title=title, ylabel="rate on held-out cases [%]", scale=100.0)


def rewards_figure(path, rows, title: str) -> Path:
    """Per-layer rewards: train_X (exploring) vs test_X (greedy, held out) (`fig_lt_reward`)."""
    series = []
    for layer in ("behavior", "throttle", "steering"):
        series += [(rows, f"r_{layer}", f"train_{layer}"),
                   (rows, f"test_{layer}_reward", f"test_{layer}")]
    return curves_figure(path, series, title=title, ylabel="episode reward")


def comparison_figure(path, runs: dict, title: str) -> Path:
    """Held-out success [%] of several methods (`fig_comparison`); `runs`: label -> rows."""
    return curves_figure(path, [(rows, "test_success", label) for label, rows in runs.items()],
                         title=title, ylabel="success on held-out cases [%]", scale=100.0)
