"""A reproduction runs its plan once: reused when finished, resumed when interrupted, and a
folder of another preset or world is refused."""

from __future__ import annotations

import csv
import functools
import json

import pytest
import ray

from hybridhrl.commands import reproduce as command
from hybridhrl.report import plan as plan_mod
from hybridhrl.report import reproduce as rep
from hybridhrl.report.backend import check_workers, processes, ray_backend
from hybridhrl.report.transfer import slug

TINY = {"seeds": 1, "episodes": 4, "scenarios": ("go_straight",),
        "methods": ("rule", "hybrid3")}


def test_plan_covers_every_method_on_both_scenarios_and_checks_its_inputs():
    plan = plan_mod.make_plan("paper")
    assert len(plan) == 18 and {r.seeds for r in plan} == {10}
    assert [r.method for r in plan[:9]] == list(plan_mod.METHODS)
    lookahead, ppo, pqn = plan[6], plan[7], plan[8]
    assert not lookahead.trains and ppo.trains and not ppo.logs_curves and plan[1].logs_curves
    assert pqn.trains and not pqn.logs_curves
    smoke = plan_mod.make_plan("smoke")  # the fast check leaves the references out
    assert [r.method for r in smoke[:6]] == list(plan_mod.PAPER_METHODS) and len(smoke) == 12
    text = plan[5]
    assert text.agent == "hybrid2" and text.overrides["exploration"]["reading"] == "paper_text"
    assert plan[2].agent == "hybrid3" and plan[2].overrides == {}
    assert not plan[0].trains and plan[1].trains
    assert str(plan[1].folder) == "runs/left_turn/hybrid2"
    assert command.PRESETS == plan_mod.PRESETS
    with pytest.raises(ValueError, match="preset"):
        plan_mod.make_plan("huge")
    with pytest.raises(ValueError, match="seeds"):
        plan_mod.make_plan("smoke", 0)


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    told = []
    report = rep.reproduce("smoke", out, progress=lambda r, t: told.append((r.method, t)),
                           **TINY)
    return out, report, told


def test_a_tiny_reproduction_writes_its_tables_figures_and_manifest(done):
    out, report, told = done
    assert told == [("rule", True), ("hybrid3", True)]
    text = report.read_text()
    assert "**Table II: go straight**" in text and "| HybridHRL 3-layer | 1 |" in text
    assert "| paper: HybridHRL 3-layer | - |" in text
    assert "fewer than 5 seeds" in text and "veh/h/lane" in text
    assert "The world's parameters" in text and "| `traffic.idm.max_decel` | 8 |" in text
    assert "| runs to do (2) |" in text and "| figures and GIFs |" in text
    for fig in ("fig_comparison.png", "fig_lc_example.png", "fig_flow_gs.png",
                "episode_gs_rule.gif", "episode_gs_hybrid3.gif"):
        assert (out / fig).stat().st_size > 1000, fig
        assert f"]({fig})" in text
    assert "## Sample efficiency" in text
    targets = text.split("## Targets")[1].split("## Sample efficiency")[0]
    assert "### Go straight, HybridHRL 3-layer" in targets and "vs the paper's 95.6 %" in targets
    from hybridhrl import sumo

    if sumo.available():  # the transfer section: both policies in SUMO, failures rendered
        assert "## Transfer to SUMO" in text and "| go straight | rule | SUMO krauss |" in text
        docs = [json.loads(p.read_text()) for p in sorted((out / "sumo").glob("*.json"))]
        assert len(docs) == 2
        for doc in docs:
            rec = doc["records"]
            failed = [i for i, (o, f) in enumerate(zip(rec["outcome"], rec["forced_brake"],
                                                       strict=True)) if o != "success" or f]
            label = doc["policy"]
            shown = sorted(out.glob(f"sumo_go-straight_{slug(label)}_case*.gif"))
            assert len(shown) == min(plan_mod.SUMO_FAILURES, len(failed)), label
            for gif in shown:
                assert gif.stat().st_size > 1000 and f"]({gif.name})" in text
    manifest = json.loads((out / rep.MANIFEST).read_text())
    assert manifest["preset"] == "smoke" and manifest["episodes"] == 4
    assert (out / "runs/go_straight/rule/eval.json").is_file()
    assert json.loads((out / "runs/go_straight/hybrid3/summary.json").read_text())["finished"]


def test_a_missed_target_gets_the_oracle_and_seed_0s_failures_rendered(done, monkeypatch):
    out, _, _ = done
    from hybridhrl.report import targets

    monkeypatch.setattr(targets, "FORCED_BRAKE_MAX", -1.0)  # any run now misses its target
    plan = plan_mod.make_plan("smoke", TINY["seeds"], TINY["scenarios"], TINY["methods"])
    [entry] = rep.target_entries(out, plan, "smoke", TINY["episodes"])
    assert (entry["scenario"], entry["method"]) == ("go_straight", "hybrid3")
    oracle = json.loads((out / "oracle_go_straight.json").read_text())
    assert entry["oracle"] == oracle and oracle["episodes"] == TINY["episodes"]
    records = rep.evaluate_policy("go_straight", rep.load_policy(
        str(out / "runs/go_straight/hybrid3"), "go_straight"), episodes=TINY["episodes"])
    fails = rep.failures(records["records"])
    brakes = entry["seed0"].pop("brakes")
    assert entry["seed0"] == targets.placement(fails, oracle)
    assert brakes["episodes"] == sum(records["records"]["forced_brake"])
    kinds = [k for _, k in targets.first_of_each_kind(fails)]
    assert [name for name, _ in entry["gifs"]] == [f"target_go_straight_hybrid3_{k}.gif"
                                                   for k in kinds]
    for name, _ in entry["gifs"]:
        assert (out / name).stat().st_size > 1000
    text = "\n".join(targets.target_section([entry]))
    assert "**missed by" in text and "The oracle solves" in text and "Seed 0 falls short" in text


def test_a_second_call_trains_nothing_and_an_interrupted_plan_resumes(done, monkeypatch):
    out, _, _ = done
    ran = []
    monkeypatch.setattr(rep, "execute", lambda run, folder, episodes: ran.append(run.method))
    from hybridhrl.sumo import rollout as sumo_rollout

    def no_sumo(*args, **kwargs):
        raise AssertionError("a finished folder ran SUMO again")

    monkeypatch.setattr(sumo_rollout, "evaluate_sumo", no_sumo)
    rep.reproduce("smoke", out, **TINY)
    assert ran == []
    (out / "runs/go_straight/rule/eval.json").rename(out / "rule.bak")  # as if killed there
    try:
        with pytest.raises(ValueError, match="left no finished results"):  # the stub wrote
            # nothing: refused before any report is made from it
            rep.reproduce("smoke", out, **TINY)
        assert ran == ["rule"]
    finally:
        (out / "rule.bak").rename(out / "runs/go_straight/rule/eval.json")


def test_the_command_runs_part_of_the_plan_and_says_each_run(done, monkeypatch, capsys):
    out, _, _ = done
    from hybridhrl import cli

    monkeypatch.setattr(rep, "execute", lambda run, folder, episodes: pytest.fail("trained"))
    argv = ["reproduce", "--preset", "smoke", "--seeds", "1", "--episodes", "4", "--jobs", "1",
            "--scenario", "go-straight", "--methods", "rule, hybrid3", "--out", str(out)]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "[1/2] go_straight/rule reused" in err and "[2/2] go_straight/hybrid3 reused" in err
    assert "**Table II: go straight**" in (out / "report.md").read_text()


def test_a_folder_of_another_preset_or_world_is_refused(done, tmp_path):
    out, _, _ = done
    with pytest.raises(ValueError, match="preset = 'smoke', not 'quick'"):
        rep.check_folder(out, rep.manifest("quick", 1, 4))
    other = rep.manifest("smoke", 1, 4)
    other["world"]["go_straight"]["x"] = 1.0
    with pytest.raises(ValueError, match="another world"):
        rep.check_folder(out, other)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty"):
        rep.check_folder(tmp_path, rep.manifest("smoke", 1, 4))


def _results(folder, run):
    """What a run leaves, less its wall-clock: the metrics per seed, the policy's bytes and
    the training curves."""
    if not run.trains:
        return rep.per_seed_metrics(folder, run)
    with open(folder / "curves.csv", newline="") as f:
        curves = [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]
    return (rep.per_seed_metrics(folder, run), (folder / "policy.ckpt").read_bytes(), curves)


def test_on_a_local_ray_instance_the_runs_give_the_local_results(done, tmp_path):
    out, _, _ = done
    plan = plan_mod.make_plan("smoke", TINY["seeds"], TINY["scenarios"], TINY["methods"])
    work = functools.partial(rep.execute, episodes=TINY["episodes"])
    finished = []

    def fail(run, folder):
        raise ValueError(f"no {run.method} today")

    with ray_backend(num_cpus=2) as on_ray:  # its workers were checked to run our source
        on_ray([(r, tmp_path / r.folder) for r in plan], work, finished.append)
        with pytest.raises(ValueError, match="no rule today"):  # a task's error, as raised
            on_ray([(plan[0], tmp_path / "failing")], fail, finished.append)
        with pytest.raises(ValueError, match="1 of 1 Ray node.* run another hybridhrl"):
            check_workers(ray, expected="the digest of another version")
    assert sorted(r.method for r in finished) == ["hybrid3", "rule"]
    for r in plan:
        assert _results(tmp_path / r.folder, r) == _results(out / r.folder, r), r.method


def test_two_local_processes_give_the_local_results(done, tmp_path):
    """`processes(2)` (the default local backend on two CPUs) runs the plan's two runs at once
    in spawned processes: the same files as one after another; a job's error is raised as
    itself."""
    out, _, _ = done
    plan = plan_mod.make_plan("smoke", TINY["seeds"], TINY["scenarios"], TINY["methods"])
    work = functools.partial(rep.execute, episodes=TINY["episodes"])
    finished = []
    processes(2)([(r, tmp_path / r.folder) for r in plan], work, finished.append)
    assert sorted(r.method for r in finished) == ["hybrid3", "rule"]
    for r in plan:
        assert _results(tmp_path / r.folder, r) == _results(out / r.folder, r), r.method
    (tmp_path / "a_file").write_text("not a folder")
    with pytest.raises(OSError):  # the worker's own error
        processes(2)([(plan[0], tmp_path / "a_file" / "x"), (plan[0], tmp_path / "a_file" / "y")],
                     work, finished.append)
    assert processes(1) is rep.local
    with pytest.raises(ValueError, match="jobs = 0"):
        processes(0)
