"""`hybridhrl bench`: every mistake refused in one line before anything is compiled."""

from __future__ import annotations

import pytest

MISTAKES = [
    (["--batch", "0"], "--batch"),
    (["--batch", "x"], "not an integer"),
    (["--batch"], "expected at least one argument"),
    (["--batch", "4", "0"], "out of range"),
    (["--batch", str(2**30)], "out of range"),
    (["--steps", "0"], "--steps"),
    (["--steps", "1e3"], "not an integer"),
    (["--repeats", "0"], "--repeats"),
    (["--scenario", "x"], "unknown scenario"),
    (["--json=1"], "ignored explicit argument"),
    (["--nosuch"], "unrecognized arguments"),
]


@pytest.mark.parametrize("argv, words", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_mistakes_are_refused_in_one_line(argv, words, refused):
    refused(["bench", *argv], words)
