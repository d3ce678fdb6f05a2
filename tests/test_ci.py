"""The CI script runs what the README tells users to run."""

from __future__ import annotations


def test_ci_runs_the_readme_test_command():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    ci = (root / ".ci" / "run").read_text()
    quick = re.search(r"pip install -e '\.\[dev\]' && (pytest[^\n]*)\n", readme)
    assert quick, "README's quick start must end its test command in `pytest ...`"
    assert f"\n{quick.group(1)}\n" in ci
