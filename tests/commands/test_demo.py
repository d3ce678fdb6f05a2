"""`hybridhrl demo`: every mistake refused in one line before anything is written; the demo
writes a GIF per scenario."""

from __future__ import annotations

import pytest

from hybridhrl import cli

from .conftest import expand

MISTAKES = [
    (["--scenario", "roundabout"], "unknown scenario 'roundabout'"),
    (["--scenario", "both-ways"], "unknown scenario"),
    (["--steps", "-3"], "--steps"),
    (["--steps", "0"], "out of range"),
    (["--steps", "many"], "not an integer"),
    (["--steps", "2.5"], "not an integer"),
    (["--seed", "-1"], "--seed"),
    (["--seed", str(2**31)], "out of range"),
    (["--fps", "0"], "--fps"),
    (["--fps", "abc"], "not a number"),
    (["--fps", "nan"], "out of range"),
    (["--fps", "1000"], "out of range"),
    (["--bench-batch", "0"], "--bench-batch"),
    (["--bench-steps", "x"], "not an integer"),
    (["--out", "{blocker}"], "is a file, not a folder"),
    (["--out", "{blocker}/sub"], "cannot create output folder"),
    (["--out", ""], "must not be empty"),
    (["--nosuch"], "unrecognized arguments"),
    (["--no-bench=1"], "ignored explicit argument"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker):
    refused(["demo", *expand(argv, blocker=blocker)], words)


def test_demo_writes_a_gif_per_scenario(tmp_path, capsys):
    import imageio.v3 as iio

    assert cli.main(["demo", "--out", str(tmp_path), "--steps", "3", "--no-bench"]) == 0
    out = capsys.readouterr().out
    for name in ("left-turn", "go-straight"):
        frames = iio.imread(tmp_path / f"{name}.gif", index=None)
        assert frames.shape[0] == 4 and frames.shape[1:3] == (640, 640)
        assert name in out


@pytest.mark.slow
def test_demo_prints_throughput(tmp_path, capsys):
    argv = ["demo", "--out", str(tmp_path), "--scenario", "left-turn", "--steps", "2",
            "--bench-batch", "2", "--bench-steps", "2"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "left-turn.gif").exists()
    assert "steps/s" in out and "batch     2" in out
