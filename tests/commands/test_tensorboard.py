"""`hybridhrl tensorboard`: every mistake refused in one line before anything is written; an
export writes one event folder per seed and refuses to write them twice."""

from __future__ import annotations

import pytest

from hybridhrl import cli
from hybridhrl.train.logs import write_csv

from .conftest import expand

ROWS = [{"chunk": 0, "seed": 0, "steps": 10, "env_steps": 40, "wall_s": 1.0, "success": 0.25},
        {"chunk": 0, "seed": 1, "steps": 10, "env_steps": 40, "wall_s": 1.0, "success": 0.75}]


@pytest.fixture
def runs(tmp_path):
    """Run folders, good and bad, in the working folder."""
    def run(name, rows=None, text=None):
        folder = tmp_path / name
        folder.mkdir()
        if rows is not None:
            write_csv(folder / "curves.csv", rows)
        if text is not None:
            (folder / "curves.csv").write_text(text)
        return folder

    logged = run("logged", ROWS)
    (logged / "tensorboard" / "seed0").mkdir(parents=True)
    (logged / "tensorboard" / "seed0" / "events.out.tfevents.1.host").write_bytes(b"x")
    return {"good": run("good", ROWS), "no_curves": run("no_curves"),
            "empty": run("empty", text="chunk,seed,env_steps\n"),
            "word": run("word", [{**ROWS[0], "success": "high"}]),
            "no_seed": run("no_seed", [{k: v for k, v in ROWS[0].items() if k != "seed"}]),
            "bad_seed": run("bad_seed", [{**ROWS[0], "seed": -1}]),
            "ragged": run("ragged", text="chunk,seed,env_steps\n0,0,40,9\n"),
            "logged": logged, "tmp": tmp_path}


MISTAKES = [
    ([], "the following arguments are required: RUN_DIR"),
    (["{tmp}/missing"], "run folder '{tmp}/missing' does not exist"),
    (["{blocker}"], "is a file, not a folder"),
    (["{no_curves}"], "no curves.csv"),
    (["{empty}"], "holds no rows"),
    (["{word}"], "success = 'high' is not a number"),
    (["{no_seed}"], "has no 'seed' and 'env_steps' columns"),
    (["{bad_seed}"], "seed = '-1' must be a whole number"),
    (["{ragged}"], "not as many cells as columns"),
    (["{good}", "--log-dir", "{blocker}"], "is a file, not a folder"),
    (["{good}", "--log-dir", "{blocker}/tb"], "is a file, not a folder"),
    (["{logged}"], "already holds TensorBoard events"),
    (["{good}", "{logged}"], "unrecognized arguments"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker, runs):
    paths = {**runs, "blocker": blocker}
    refused(["tensorboard", *expand(argv, **paths)], expand([words], **paths)[0])


def test_without_tensorboardx_is_refused(refused, runs, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # import fails as if not installed
    refused(["tensorboard", str(runs["good"])], "hybridhrl[tensorboard]")


def test_export_writes_each_seed_and_overwrite_replaces(runs, capsys):
    good, logged = runs["good"], runs["logged"]
    assert cli.main(["tensorboard", str(good)]) == 0
    assert "wrote 2 rows" in capsys.readouterr().out
    for s in (0, 1):
        assert len(list((good / "tensorboard" / f"seed{s}").glob("events.out.tfevents.*"))) == 1
    assert cli.main(["tensorboard", str(good)]) == 2  # a second export would double the curves
    assert "--overwrite" in capsys.readouterr().err
    assert cli.main(["tensorboard", str(logged), "--overwrite"]) == 0
    events = list((logged / "tensorboard").glob("seed*/events.out.tfevents.*"))
    assert len(events) == 2 and all(e.name != "events.out.tfevents.1.host" for e in events)
    other = runs["tmp"] / "elsewhere"
    assert cli.main(["tensorboard", str(good), "--log-dir", str(other)]) == 0
    assert sorted(p.name for p in other.iterdir()) == ["seed0", "seed1"]
