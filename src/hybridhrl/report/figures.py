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


GIF_SIZE = 320  # [px] the report's animations (the whole box and ~25 m of each arm)


def gif_view():
    """The `hybridhrl.env.render.View` of the report's animations: the default view's extent
    at GIF_SIZE x GIF_SIZE pixels."""
    from hybridhrl.env.render import DEFAULT_VIEW, View

    scale = DEFAULT_VIEW.pixels_per_metre * GIF_SIZE / 640
    return View(pixels_per_metre=scale, width=GIF_SIZE, height=GIF_SIZE)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure():
    """A new (plt, fig, ax) of the report's size: 640 x 400 px."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    return plt, fig, ax


def _save(plt, fig, ax, path, *, title: str, xlabel: str, ylabel: str,
          legend_size: int | None = 8) -> Path:
    """Title, axis labels, grid and (unless `legend_size` is None) a legend, then write the
    PNG to `path` and close the figure."""
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend_size is not None:
        ax.legend(loc="best", fontsize=legend_size)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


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
    plt, fig, ax = _figure()
    drawn = [_band(ax, rows, col, label, scale) for rows, col, label in series]
    if not any(drawn):
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    return _save(plt, fig, ax, path, title=title, xlabel="env steps per seed", ylabel=ylabel,
                 legend_size=8 if any(drawn) else None)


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


# ------------------------------------------------------------------ episodes of a policy
FIGURES.update({
    "fig_lt_rule_v": "left turn, rule: speed along the first test cases, proactive steps marked",
    "fig_lt_hrl_v": "left turn, HybridHRL 2-layer: the same test cases",
    "fig_lc_example": "go straight, HybridHRL: trajectories of the first test cases, coloured "
                      "by option",
})


def _episodes(trace, n: int):
    """[(alive mask (T,), trace fields as numpy)] of the first `n` episodes of a Trajectory."""
    fields = {f: np.asarray(getattr(trace, f)) for f in ("x", "y", "speed", "option", "alive")}
    return [{f: v[i] for f, v in fields.items()} for i in range(min(n, fields["x"].shape[0]))]


def velocity_figure(path, trace, title: str, dt: float = 0.1, episodes: int = 5) -> Path:
    """Speed [m/s] over time of the first `episodes` of `trace` (a `Trajectory`), the steps
    under the proactive option (GO) drawn thick (`fig_lt_rule_v`, `fig_lt_hrl_v`)."""
    plt, fig, ax = _figure()
    for i, ep in enumerate(_episodes(trace, episodes)):
        t = np.arange(ep["x"].shape[0]) * dt
        alive = ep["alive"]
        line, = ax.plot(t[alive], ep["speed"][alive], lw=1.0, label=f"case {i}")
        go = np.where(alive & (ep["option"] == 1), ep["speed"], np.nan)
        ax.plot(t, go, lw=3.0, color=line.get_color(), alpha=0.6)
    return _save(plt, fig, ax, path, title=title, xlabel="time [s] (thick: proactive option)",
                 ylabel="ego speed [m/s]")


def trajectory_figure(path, trace, title: str, episodes: int = 5,
                      lane_width: float = 3.5) -> Path:
    """x-y paths of the first `episodes` of `trace`, each step coloured by its option
    (conservative / proactive), over the two northbound lanes' edges (`fig_lc_example`)."""
    plt, fig, ax = _figure()
    for k in range(3):
        ax.axvline(k * lane_width, color="0.5", lw=0.8, ls="--" if k == 1 else "-", zorder=0)
    colours = {0: "tab:blue", 1: "tab:red"}
    for ep in _episodes(trace, episodes):
        alive = ep["alive"]
        ax.plot(ep["x"][alive], ep["y"][alive], color="0.8", lw=0.8, zorder=1)
        for option, colour in colours.items():
            m = alive & (ep["option"] == option)
            ax.scatter(ep["x"][m], ep["y"][m], s=3, color=colour, zorder=2)
    for option, name in ((0, "conservative (follow)"), (1, "proactive (lane change)")):
        ax.scatter([], [], s=10, color=colours[option], label=name)
    return _save(plt, fig, ax, path, title=title, xlabel="x [m] (east)",
                 ylabel="y [m] (north)")


# ------------------------------------------------------------------ against traffic flow
FIGURES["fig_flow"] = ("success (solid) and forced-brake rate (dashed) of the rule and "
                       "HybridHRL against traffic flow, the trained policies unchanged")


def flow_figure(path, series: dict, title: str) -> Path:
    """`series`: label -> list of (flow [veh/h/lane], success, forced_brake), rates in [0, 1];
    success drawn solid, forced brake dashed in the same colour (`fig_flow`)."""
    plt, fig, ax = _figure()
    for label, pts in series.items():
        pts = sorted(pts)
        flow = [p[0] for p in pts]
        line, = ax.plot(flow, [100 * p[1] for p in pts], marker="o", label=f"{label}: success")
        ax.plot(flow, [100 * p[2] for p in pts], marker="x", ls="--", color=line.get_color(),
                label=f"{label}: forced brake")
    ax.set_ylim(-2, 102)
    return _save(plt, fig, ax, path, title=title, xlabel="traffic flow [veh/h/lane]",
                 ylabel="rate on test cases [%]", legend_size=7)
