"""`hybridhrl oracle`: every mistake (names, numbers, paths, checkpoints) refused in one line
before anything is compiled or written."""

from __future__ import annotations

import pytest

from .conftest import expand

MISTAKES = [
    (["--scenario", "roundabout"], "unknown scenario 'roundabout'"),
    (["--scenario", "both"], "unknown scenario 'both'"),
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "lots"], "not an integer"),
    (["--density", "-1"], "--density"),
    (["--seed", "-1"], "--seed"),
    (["--policy", "nope"], "unknown policy 'nope'"),
    (["--policy", "{ckpts}/none.ckpt"], "none.ckpt' does not exist"),
    (["--policy", "{ckpts}/truncated.ckpt"], "truncated"),
    (["--policy", "{ckpts}/foreign.ckpt"], "not a hybridhrl checkpoint"),
    (["--policy", "{ckpts}/empty_run"], "holds no policy.ckpt"),
    (["--policy", "{ckpts}/state.ckpt"], "training state"),
    (["--policy", "{ckpts}/gs.ckpt"], "trained on 'go_straight'"),
    (["--policy", "{ckpts}/lt_run", "--train-seed", "7"], "train_seed = 7 is out of range"),
    (["--train-seed", "1"], "--train-seed needs --policy"),
    (["--policy", "rule", "--train-seed", "1"], "not a checkpoint"),
    (["--out", "c.txt"], "must end in .json"),
    (["--out", "{blocker}/c.json"], "is a file, not a folder"),
    (["--json=yes"], "ignored explicit argument"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker, ckpts):
    refused(["oracle", *expand(argv, blocker=blocker, ckpts=ckpts)], words)
