"""Run a reproduction plan into one folder and write its report.

    DIR/reproduce.json        what this folder reproduces: version, preset, seeds, cases, world
    DIR/runs/<scenario>/rule/eval.json          the rule (and the look-ahead) on the test cases
    DIR/runs/<scenario>/<method>/               a `hybridhrl train --out` folder per method
                                                (a peer learner: `train.peer.run_peer`'s,
                                                the same files but curves.csv)
    DIR/report.md, DIR/fig_*.png                the tables and figures

Finished runs are reused and an unfinished training resumes from its `state.ckpt`, so an
interrupted reproduction continues where it stopped and a second call over a finished folder
trains nothing. A folder written for another preset, seed count, number of cases, world or
version is refused (ValueError), never overwritten. The runs to do are handed to a backend
(report.backend: this process, or one Ray task each); the figures and report.md are made here.
"""

from __future__ import annotations

import datetime
import functools
import json
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import jax

from hybridhrl import __version__
from hybridhrl._io import atomic_write_json, atomic_write_text
from hybridhrl.agents.names import PEER_AGENTS
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.brakes import brake_moments, summarize_moments
from hybridhrl.evaluate.calibration import measured_flow
from hybridhrl.evaluate.harness import enable_compilation_cache, evaluate_policy, records_dict
from hybridhrl.evaluate.oracle import solvability
from hybridhrl.evaluate.policies import env_for, load_policy
from hybridhrl.evaluate.rollout import case_keys, rollout
from hybridhrl.evaluate.seeds import NUM_TEST_CASES, train_seed
from hybridhrl.evaluate.sweep import density_params
from hybridhrl.evaluate.tables import COLUMNS
from hybridhrl.report import figures
from hybridhrl.report.backend import Backend, local
from hybridhrl.report.efficiency import FRACTION, efficiency_cells
from hybridhrl.report.plan import (
    LABELS,
    MIN_REPORTED_SEEDS,
    ORACLE_CASES,
    SCENARIOS,
    SUMO_CASES,
    SUMO_FAILURES,
    PlannedRun,
    headline_method,
    make_plan,
)
from hybridhrl.report.tables import beats_baselines, comparisons, scenario_table, world_table
from hybridhrl.report.targets import (
    TARGETS,
    failures,
    first_of_each_kind,
    missed,
    placement,
    target_section,
)
from hybridhrl.train.config import load_preset
from hybridhrl.train.driver import run_training
from hybridhrl.train.logs import curve_rows

MANIFEST = "reproduce.json"
MANIFEST_VERSION = 1
METRIC_KEYS = tuple(k for k, _, _ in COLUMNS)


def world_fingerprint() -> dict:
    """Every default parameter of both scenarios, as {scenario: {path: value}}."""
    out = {}
    for s in SCENARIOS:
        leaves = jax.tree_util.tree_flatten_with_path(default_params(s))[0]
        out[s] = {jax.tree_util.keystr(p): float(v) for p, v in leaves}
    return out


def manifest(preset: str, seeds: int, episodes: int) -> dict:
    return {"format_version": MANIFEST_VERSION, "hybridhrl": __version__, "preset": preset,
            "seeds": int(seeds), "episodes": int(episodes), "world": world_fingerprint()}


def check_folder(out: Path, wanted: dict) -> None:
    """ValueError unless `out` is new, empty, or a reproduction of exactly `wanted`."""
    path = out / MANIFEST
    if not path.is_file():
        if out.is_dir() and any(out.iterdir()):
            raise ValueError(f"--out {str(out)!r} is not empty and holds no {MANIFEST}: "
                             "choose a new folder")
        return
    try:
        have = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ValueError(f"{str(path)!r} is not readable JSON ({err})") from None
    for key in ("format_version", "hybridhrl", "preset", "seeds", "episodes"):
        if have.get(key) != wanted[key]:
            raise ValueError(f"--out {str(out)!r} holds a reproduction with {key} = "
                             f"{have.get(key)!r}, not {wanted[key]!r}: choose a new folder")
    if have.get("world") != wanted["world"]:
        raise ValueError(f"--out {str(out)!r} holds a reproduction of another world (its "
                         "default parameters differ): choose a new folder")


def run_done(folder: Path, run: PlannedRun) -> bool:
    if not run.trains:
        return (folder / "eval.json").is_file()
    summary = folder / "summary.json"
    if not summary.is_file():
        return False
    doc = json.loads(summary.read_text(encoding="utf-8"))
    return bool(doc.get("finished")) and bool(doc.get("final_eval"))


def execute(run: PlannedRun, folder: Path, episodes: int) -> None:
    """Evaluate the rule or the look-ahead, train (resuming) the learned method or train a
    peer learner (from the start: its one program has no checkpoints; its progress lines go
    to `folder`/progress.log), into `folder`. Turns on
    JAX's persistent compilation cache (a worker process is a fresh interpreter): runs that
    compile the same program (the evaluations of the 2-layer variants, the figures'
    rollouts at other densities) compile it once."""
    enable_compilation_cache()
    folder.mkdir(parents=True, exist_ok=True)
    if not run.trains:
        doc = evaluate_policy(run.scenario, load_policy(run.method, run.scenario),
                              policy_name=run.method, episodes=episodes)
        doc.pop("records", None)
        atomic_write_json(folder / "eval.json", doc)
        return
    if run.method in PEER_AGENTS:
        from hybridhrl.train.peer import preset_config, run_peer

        def log(line: str) -> None:  # a worker's progress, for `tail -f`
            with open(folder / "progress.log", "a", encoding="utf-8") as f:
                f.write(line + "\n")

        run_peer(preset_config(run.method, run.preset, run.scenario, run.seeds), folder,
                 seed=train_seed(0), test_cases=episodes, log=log)
        return
    config = load_preset(run.preset, scenario=run.scenario, agent=run.agent,
                         num_seeds=run.seeds, **run.overrides)
    run_training(config, folder, seed=train_seed(0),
                 resume=(folder / "state.ckpt").is_file(), progress=False,
                 test_cases=episodes, log=lambda *_: None)


def per_seed_metrics(folder: Path, run: PlannedRun) -> dict:
    """{metric: [value per seed]} of a finished run (the rule: one value)."""
    if not run.trains:
        m = json.loads((folder / "eval.json").read_text(encoding="utf-8"))["metrics"]
        return {k: [float(m[k])] for k in METRIC_KEYS if m.get(k) is not None}
    ev = json.loads((folder / "summary.json").read_text(encoding="utf-8"))["final_eval"]
    return {k: [float(x) for x in ev[k]["per_seed"]] for k in METRIC_KEYS if k in ev}


def wall_of(folder: Path, run: PlannedRun) -> float:
    name = "eval.json" if not run.trains else "summary.json"
    doc = json.loads((folder / name).read_text(encoding="utf-8"))
    return float(doc.get("wall_time_s" if not run.trains else "wall_s", 0.0))


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10, cwd=Path(__file__).parent,
                              check=True).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


EPISODE_FIGURE_CASES = 5  # test cases drawn in the velocity and trajectory figures


def episode_trace(scenario: str, policy_name: str, cases: int = EPISODE_FIGURE_CASES):
    """The ego Trajectory of `policy_name` (rule or a run folder; its seed 0) on the first
    test cases: the same scenes for every policy."""
    policy = load_policy(policy_name, scenario)
    env = env_for(scenario, policy)
    _, trace = rollout(env, policy, default_params(scenario), case_keys(episodes=cases),
                       trajectory=True)
    return trace


def episode_gif(scenario: str, policy_name: str, path: Path, case: int = 0) -> str:
    """Render test case `case` of `policy_name` to a GIF at `path`; returns the outcome."""
    from hybridhrl.env.render import option_caption, render_episode, rollout_frames

    policy = load_policy(policy_name, scenario)
    env = env_for(scenario, policy)
    params = default_params(scenario)
    frames, outcome = rollout_frames(env, params, case_keys(episodes=case + 1)[case], policy,
                                     int(params.max_steps), view=figures.gif_view(),
                                     caption_fn=option_caption(scenario), return_outcome=True)
    render_episode(frames, path, fps=10)
    return outcome


FLOW_FACTORS = (0.5, 1.0, 1.5)  # densities of the flow figure, times the calibrated one
FLOW_CASES = 100  # test cases per point of the flow figure (at most --episodes)


def flow_points(scenario: str, policy_names: dict, episodes: int) -> dict:
    """label -> [(flow, success, forced_brake)] of each policy in `policy_names` (label ->
    rule or run folder) at FLOW_FACTORS times the default density, on the first test cases;
    the policies are not retrained. The flow of a density is measured once for all."""
    base = float(default_params(scenario).scene.density)
    settings = [density_params(scenario, f * base) for f in FLOW_FACTORS]
    flows = [measured_flow(scenario, p, episodes=min(episodes, 50)) for p in settings]
    out = {}
    for label, name in policy_names.items():
        policy = load_policy(name, scenario)
        metrics = [evaluate_policy(scenario, policy, params=p, episodes=episodes)["metrics"]
                   for p in settings]
        out[label] = [(f, m["success"], m["forced_brake"]) for f, m in
                      zip(flows, metrics, strict=True)]
    return out


def _plan_policies(plan, runs_dir: Path):
    """(runs, source, best) of a plan: runs by (scenario, method); `source(scenario, method)`,
    what `load_policy` takes for a method of the plan (rule or its run folder); the headline
    learned method of each scenario (None when the plan has none)."""
    runs = {(r.scenario, r.method): r for r in plan}

    def source(scenario, method):
        run = runs[(scenario, method)]
        return method if not run.trains else str(runs_dir / run.folder)

    best = {s: headline_method(s, {m for (sc, m) in runs if sc == s}) for s in SCENARIOS}
    return runs, source, best


def write_figures(out: Path, plan, runs_dir: Path, episodes: int) -> list[tuple[str, str]]:
    """The figures whose runs are in the plan; [(file name, caption)]."""
    made = []
    runs, source, best = _plan_policies(plan, runs_dir)
    if ("left_turn", "rule") in runs:
        figures.velocity_figure(out / "fig_lt_rule_v.png", episode_trace("left_turn", "rule"),
                                "Left turn, rule: speed and decisions")
        made.append(("fig_lt_rule_v.png", figures.FIGURES["fig_lt_rule_v"]))
    if ("left_turn", "hybrid2") in runs:
        trace = episode_trace("left_turn", source("left_turn", "hybrid2"))
        figures.velocity_figure(out / "fig_lt_hrl_v.png", trace,
                                "Left turn, HybridHRL 2-layer: speed and decisions")
        made.append(("fig_lt_hrl_v.png", figures.FIGURES["fig_lt_hrl_v"]))
    if best["go_straight"] is not None:
        trace = episode_trace("go_straight", source("go_straight", best["go_straight"]))
        figures.trajectory_figure(out / "fig_lc_example.png", trace,
                                  "Go straight, HybridHRL: trajectories and options")
        made.append(("fig_lc_example.png", figures.FIGURES["fig_lc_example"]))
    for scenario in SCENARIOS:
        short = "lt" if scenario == "left_turn" else "gs"
        for method in ("rule", best[scenario]):
            if method is None or (scenario, method) not in runs:
                continue
            name = f"episode_{short}_{method}.gif"
            outcome = episode_gif(scenario, source(scenario, method), out / name)
            made.append((name, f"{scenario.replace('_', ' ')}, {LABELS[method]}, test case 0: "
                               f"{outcome}"))
    cases = min(episodes, FLOW_CASES)
    for scenario in SCENARIOS:
        if (scenario, "rule") not in runs or best[scenario] is None:
            continue
        series = flow_points(scenario, {"rule": "rule", LABELS[best[scenario]]:
                                        source(scenario, best[scenario])}, cases)
        name = f"fig_flow_{'lt' if scenario == 'left_turn' else 'gs'}.png"
        figures.flow_figure(out / name, series,
                            f"{scenario.replace('_', ' ').capitalize()}: against traffic flow")
        made.append((name, f"{scenario.replace('_', ' ')}: " + figures.FIGURES["fig_flow"]))
    lt = runs.get(("left_turn", "hybrid2"))
    if lt is not None:
        rows = curve_rows(runs_dir / lt.folder)
        figures.rates_figure(out / "fig_lt_succ.png", rows,
                             "Left turn, HybridHRL 2-layer: held-out rates")
        figures.rewards_figure(out / "fig_lt_reward.png", rows,
                               "Left turn, HybridHRL 2-layer: per-layer rewards")
        made += [("fig_lt_succ.png", figures.FIGURES["fig_lt_succ"]),
                  ("fig_lt_reward.png", figures.FIGURES["fig_lt_reward"])]
    gs = {r.label: curve_rows(runs_dir / r.folder) for (s, _), r in runs.items()
          if s == "go_straight" and r.logs_curves}
    if gs:
        figures.comparison_figure(out / "fig_comparison.png", gs,
                                  "Go straight: held-out success during training")
        made.append(("fig_comparison.png", figures.FIGURES["fig_comparison"]))
    return made


def oracle_of(out: Path, scenario: str, cases: int) -> dict:
    """The solvability oracle on the first `cases` test cases of `scenario`, cached in
    DIR/oracle_<scenario>.json: it depends on the world and the cases, which the manifest
    pins, and on the rule's code (its threshold grid is among the members): delete the file
    after changing the rule."""
    path = out / f"oracle_{scenario}.json"
    if path.is_file():
        doc = json.loads(path.read_text(encoding="utf-8"))
        if doc.get("episodes") == cases:
            return doc
    doc = solvability(scenario, episodes=cases)
    atomic_write_json(path, doc)
    return doc


def target_entries(out: Path, plan, preset: str, episodes: int) -> list[dict]:
    """The targets section's data (report.targets.target_section) for the runs of `plan`: a
    missed target gets the oracle and seed 0's failures on the first ORACLE_CASES test cases
    (with its forced brakes taken apart, evaluate.brakes), the first failure of each kind
    rendered as DIR/target_<scenario>_<method>_<kind>.gif."""
    runs, source, _ = _plan_policies(plan, out)
    cases = min(episodes, ORACLE_CASES[preset])
    entries = []
    for scenario, method in TARGETS:
        run = runs.get((scenario, method))
        if run is None:
            continue
        metrics = per_seed_metrics(out / run.folder, run)
        entry = {"scenario": scenario, "method": method, "success": metrics["success"],
                 "forced_brake": metrics["forced_brake"], "oracle": None, "seed0": None,
                 "gifs": []}
        if missed(scenario, method, metrics):
            policy = source(scenario, method)
            loaded, params = load_policy(policy, scenario), default_params(scenario)
            rec, moments = brake_moments(env_for(scenario, loaded), loaded, params,
                                         case_keys(episodes=cases))
            fails = failures(records_dict(rec))
            entry["oracle"] = oracle_of(out, scenario, cases)
            entry["seed0"] = {**placement(fails, entry["oracle"]),
                              "brakes": summarize_moments(moments, float(params.dt))}
            for case, kind in first_of_each_kind(fails):
                name = f"target_{scenario}_{method}_{kind}.gif"
                outcome = episode_gif(scenario, policy, out / name, case=case)
                caption = (f"{scenario.replace('_', ' ')}, {LABELS[method]}, seed 0, test "
                           f"case {case}: {kind.replace('_', ' ')}")
                if outcome.replace("-", "_") != kind:  # a forced brake: the episode may
                    caption += f" (the episode ends in {outcome.replace('_', ' ')})"  # succeed
                entry["gifs"].append((name, caption))
        entries.append(entry)
    return entries


def transfer_policies(plan, runs_dir: Path) -> dict:
    """(scenario, label) -> policy source of the transfer section: the rule and the headline
    learned method of each scenario (its seed 0)."""
    runs, source, best = _plan_policies(plan, runs_dir)
    out = {}
    for scenario in SCENARIOS:
        for method in ("rule", best[scenario]):
            if method is not None and (scenario, method) in runs:
                label = LABELS[method] + ("" if method == "rule" else ", seed 0")
                out[(scenario, label)] = source(scenario, method)
    return out


def transfer_section(transfer) -> list[str]:
    """Markdown of the SUMO transfer section (`transfer`: None when SUMO is not installed,
    else {cases, model, rows})."""
    from hybridhrl.report.transfer import transfer_table

    lines = ["## Transfer to SUMO", ""]
    if transfer is None:
        return lines + ["SUMO is not installed (`pip install 'hybridhrl[sumo]'`): no transfer "
                        "table.", ""]
    lines += [f"The same policies on the first {transfer['cases']} test cases in our world and "
              f"in SUMO's traffic ({transfer['model']}; `hybridhrl.sumo`, docs/sumo.md): the "
              "initial scene is ours, then SUMO drives every car but the ego.", ""]
    lines += transfer_table(transfer["rows"], transfer["model"]) + [""]
    for r in transfer["rows"]:
        for name, caption in r["failures"]:
            lines += [f"![{caption}]({name})", "", f"*{caption}.*", ""]
    return lines


def efficiency_section(out: Path, plan) -> list[str]:
    """Markdown: episodes and wall-clock to first reach 90 % of the final held-out success,
    per learned run, and the paper's claim (HybridHRL faster than DDQN and the ablation)."""
    lines = ["## Sample efficiency", "",
             f"Episodes and wall-clock (all seeds of a run train side by side) until each seed "
             f"first reaches {100 * FRACTION:.0f} % of its final held-out success; mean "
             "[95 % bootstrap interval] over the seeds that reach it.", "",
             "| scenario | method | episodes | wall [s] | seeds reaching it |",
             "|---|---|---:|---:|---:|"]
    means = {}
    for r in plan:
        if not r.logs_curves:
            continue
        c = efficiency_cells(curve_rows(out / r.folder))
        means[(r.scenario, r.method)] = c["mean_episodes"]
        lines.append(f"| {r.scenario} | {r.label} | {c['episodes']} | {c['wall']} | "
                     f"{c['reached']} |")
    lines.append("")
    for (scenario, method), m in means.items():
        if method not in ("hybrid2", "hybrid3") or m is None:
            continue
        for other in ("ddqn", "hybrid2-noheur"):
            o = means.get((scenario, other))
            if o is None:
                continue
            verdict = "needs fewer" if m < o else "does not need fewer"
            lines.append(f"- {scenario}: {method} {verdict} episodes than {other} "
                         f"({m:.0f} vs {o:.0f}; paper: fewer).")
    return lines


def write_report(out: Path, plan, info: dict) -> Path:
    """DIR/report.md from the finished runs of `plan`."""
    lines = [f"# HybridHRL reproduction (`{info['preset']}` preset)", "",
             f"Written {info['date']} by hybridhrl {__version__} (commit {info['commit']}); "
             f"{info['seeds']} seed(s) per learned method, {info['episodes']} test cases, "
             "each learned row the single shipped policy of each seed (the paper's setting).",
             ""]
    if info["seeds"] < MIN_REPORTED_SEEDS:
        lines += [f"With fewer than {MIN_REPORTED_SEEDS} seeds the intervals below are "
                  "indicative only.", ""]
    lines += ["World: the defaults (`hybridhrl.env.params.default_params`): "
              + "; ".join(f"{s.replace('_', ' ')} density {d:g} veh/km/lane, flow "
                          f"{info['flow'][s]:.0f} veh/h/lane" for s, d in info["density"].items())
              + ". *Forced brake*: episodes in which a background car braked harder than "
              "4 m/s² for the ego; *safe success*: success without one (not in the paper).", ""]
    lines += world_table(info["world"]) + [""]
    for scenario in SCENARIOS:
        runs = [r for r in plan if r.scenario == scenario]
        if not runs:
            continue
        results = {r.method: per_seed_metrics(out / r.folder, r) for r in runs}
        lines += [scenario_table(scenario, results), ""]
        lines += comparisons(scenario, results) + beats_baselines(scenario, results) + [""]
    lines += target_section(info["targets"])
    lines += efficiency_section(out, plan) + [""]
    lines += transfer_section(info.get("transfer"))
    for name, caption in info["figures"]:
        lines += [f"![{caption}]({name})", "", f"*{caption}.*", ""]
    lines += ["## Wall-clock", "", "| run | seeds | wall [s] |", "|---|---:|---:|"]
    for r in plan:
        lines.append(f"| {r.scenario} / {r.label} | {r.seeds if r.trains else '-'} | "
                     f"{wall_of(out / r.folder, r):.0f} |")
    lines += ["", "This call, part by part (the runs it had to do, then the report; cached "
              "oracle and SUMO results are reused):", "", "| part | wall [s] |", "|---|---:|"]
    lines += [f"| {part} | {seconds:.0f} |" for part, seconds in info["parts"].items()]
    lines += ["", f"Total for this call: {info['wall']:.0f} s.", ""]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def sumo_transfer(out: Path, plan, preset: str, episodes: int, model: str = "krauss"):
    """The transfer section's data ({cases, model, rows}), or None without the sumo extra."""
    from hybridhrl import sumo

    if not sumo.available():
        return None
    from hybridhrl.report.transfer import transfer_rows

    cases = min(episodes, SUMO_CASES[preset])
    rows = transfer_rows(transfer_policies(plan, out), cases, model=model, cache=out / "sumo",
                         failures=SUMO_FAILURES, figure_dir=out)
    return {"cases": cases, "model": model, "rows": rows}


def reproduce(preset: str, out, *, seeds: int | None = None, episodes: int = NUM_TEST_CASES,
              scenarios=SCENARIOS, methods=None,
              progress: Callable[[PlannedRun, bool], object] | None = None,
              backend: Backend = local) -> Path:
    """Run (or reuse) every run of the plan into `out`, then write the report; returns the
    report's path. `progress(run, trained)` is told after each run (trained: False when the
    run was reused). The runs to do go to `backend` (report.backend: `local`, or the one
    `ray_backend` yields); the figures and the report are made here."""
    plan = make_plan(preset, seeds, scenarios, **({} if methods is None else
                                                  {"methods": methods}))
    out = Path(out)
    wanted = manifest(preset, plan[0].seeds, episodes)
    check_folder(out, wanted)
    enable_compilation_cache()
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / MANIFEST, wanted)
    t0 = time.perf_counter()
    told = progress or (lambda run, trained: None)
    jobs = []
    for run in plan:
        if run_done(out / run.folder, run):
            told(run, False)
        else:
            jobs.append((run, out / run.folder))

    def finished(run):
        if not run_done(out / run.folder, run):
            raise ValueError(f"{run.scenario}/{run.method} ran but left no finished results in "
                             f"{str(out / run.folder)!r} (on a Ray cluster, every node must "
                             "see the --out folder at the same path)")
        told(run, True)

    parts = {}

    def timed(part: str, fn, *args):
        start = time.perf_counter()
        value = fn(*args)
        parts[part] = time.perf_counter() - start
        return value

    timed(f"runs to do ({len(jobs)})", backend, jobs,
          functools.partial(execute, episodes=episodes), finished)
    world = {s: wanted["world"][s] for s in scenarios}
    info = {
        "preset": preset, "seeds": plan[0].seeds, "episodes": episodes, "commit": _commit(),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "world": world,
        "density": {s: world[s][".scene.density"] for s in scenarios},
        "flow": timed("measured flow", lambda: {s: measured_flow(s, episodes=min(200, episodes))
                                                for s in scenarios}),
        "figures": timed("figures and GIFs", write_figures, out, plan, out, episodes),
        "targets": timed("targets (oracle, failures rendered)", target_entries, out, plan,
                         preset, episodes),
        "transfer": timed("SUMO transfer", sumo_transfer, out, plan, preset, episodes),
        "parts": parts,
    }
    info["wall"] = time.perf_counter() - t0
    return write_report(out, plan, info)
