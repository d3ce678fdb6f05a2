"""`hybridhrl render`: every mistake (names, numbers, paths, checkpoints) refused in one line
before anything is written or compiled."""

from __future__ import annotations

import pytest

from .conftest import expand

MISTAKES = [
    (["--seed", "1", "--case", "2"], "give --seed or --case, not both"),
    (["--case", "-1"], "--case"),
    (["--scenario", "roundabout"], "unknown scenario 'roundabout'"),
    (["--scenario", "both"], "unknown scenario 'both'"),
    (["--out", "episode.png"], ".gif or .mp4"),
    (["--out", "{folder_gif}"], "is a folder"),
    (["--out", "{blocker}/ep.gif"], "is a file, not a folder"),
    (["--out", "new/sub/ep.gif", "--policy", "telepathy"], "unknown policy 'telepathy'"),
    (["--policy", "{ckpts}/truncated.ckpt"], "truncated"),
    (["--policy", "{ckpts}/foreign.ckpt"], "not a hybridhrl checkpoint"),
    (["--policy", "{ckpts}/model.pt"], "not a hybridhrl checkpoint"),
    (["--policy", "{ckpts}/missing.ckpt"], "does not exist"),
    (["--policy", "{ckpts}/empty_run"], "holds no policy.ckpt"),
    (["--policy", "{ckpts}/bad_header.ckpt"], "cannot read"),
    (["--policy", "{ckpts}/gs.ckpt"], "trained on 'go_straight'"),
    (["--policy", "{ckpts}/state.ckpt"], "training state"),
    (["--policy", "rule", "--train-seed", "1"], "not a checkpoint"),
    (["--policy", "{ckpts}/lt_run", "--train-seed", "9"], "train_seed = 9 is out of range"),
    (["--train-seed", "-1"], "--train-seed"),
    (["--fps", "0"], "--fps"),
    (["--size", "8"], "--size"),
    (["--size", "big"], "not an integer"),
    (["--scale", "0"], "--scale"),
    (["--steps", "0"], "--steps"),
    (["--seed", "x"], "not an integer"),
    (["--out"], "expected one argument"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused, blocker, ckpts, tmp_path):
    (tmp_path / "ep.gif").mkdir()
    refused(["render", *expand(argv, blocker=blocker, ckpts=ckpts,
                               folder_gif=tmp_path / "ep.gif")], words)
