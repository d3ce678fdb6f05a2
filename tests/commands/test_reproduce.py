"""`hybridhrl reproduce`: mistakes refused in one line, nothing written or compiled."""

from __future__ import annotations

import json
import sys

import pytest

from hybridhrl.report.reproduce import MANIFEST, manifest

from .conftest import expand


@pytest.fixture
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce_inputs")
    other = root / "other"
    other.mkdir()
    (other / MANIFEST).write_text(json.dumps(manifest("paper", 10, 500)))
    foreign = root / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    blocker = root / "blocker"
    blocker.write_text("a file")
    return {"other": other, "foreign": foreign, "blocker": blocker}


MISTAKES = [
    (["--preset", "huge"], "invalid choice: 'huge'"),
    (["--seeds", "0"], "--seeds"),
    (["--seeds", "many"], "not an integer"),
    (["--episodes", "0"], "--episodes"),
    (["--out", "{blocker}"], "is a file"),
    (["--out", "{other}"], "preset = 'paper', not 'quick'"),
    (["--out", "{foreign}"], "not empty"),
    (["--backend", "cluster"], "invalid choice: 'cluster'"),
    (["--address", "127.0.0.1:6379"], "--address needs --backend ray"),
    (["--backend", "ray", "--jobs", "2"], "--jobs is for --backend local"),
    (["--jobs", "0"], "--jobs"),
    (["--methods", "hybrid2,oracle"], "--methods: 'oracle' must be one of"),
    (["--methods", ","], "--methods names no method"),
    (["--scenario", "roundabout"], "--scenario"),
    (["--backend", "ray", "--address", "head-node"], "must be HOST:PORT"),
    (["--backend", "ray", "--address", "127.0.0.1:1"], "is unreachable"),
    (["--backend", "ray", "--address", "127.0.0.1:1", "--out", "{other}"],
     "preset = 'paper', not 'quick'"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, folders):
    refused(["reproduce", *expand(argv, **folders)], words)


def test_the_ray_backend_without_ray_names_the_extra(refused, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed
    refused(["reproduce", "--backend", "ray"], "pip install 'hybridhrl[ray]'")


def test_the_per_run_line_gives_hours_minutes_seconds():
    from hybridhrl.commands.reproduce import run_clock

    assert run_clock(0) == "0:00:00" and run_clock(59.6) == "0:01:00"
    assert run_clock(3723) == "1:02:03" and run_clock(36000 + 61) == "10:01:01"
