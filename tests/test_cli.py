"""The command line: help everywhere, one-line errors with exit code 2, the demo writes GIFs."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hybridhrl import cli


@pytest.mark.parametrize("argv", [["--help"], *([name, "--help"] for name in cli.COMMANDS)])
def test_help_exits_zero(argv, capsys):
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: hybridhrl")


def test_top_level_help_lists_every_command(capsys):
    cli.main(["--help"])
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("hybridhrl: error: ")
    return err[0]


@pytest.mark.parametrize("argv, words", [
    (["render", "--scenario", "roundabout"], "unknown scenario 'roundabout'"),
    (["demo", "--scenario", "both-ways"], "unknown scenario"),
    (["demo", "--steps", "-3"], "--steps"),
    (["demo", "--steps", "many"], "not an integer"),
    (["render", "--fps", "0"], "--fps"),
    (["bench", "--batch", "0"], "--batch"),
    (["render", "--out", "episode.png"], ".gif or .mp4"),
    (["render", "--policy", "telepathy", "--steps", "1"], "unknown"),
    (["evaluate", "--policy", "rule", "--ensemble"], "not a checkpoint"),
    (["nonsense"], "invalid choice"),
    ([], "choose a command"),
])
def test_user_mistakes_exit_2_with_one_line(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    line = _one_error_line(capsys)
    assert words in line


def test_unwritable_output_exits_2(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert cli.main(["demo", "--out", str(blocker / "sub"), "--no-bench"]) == 2
    assert "cannot create output folder" in _one_error_line(capsys)
    assert cli.main(["render", "--out", str(blocker / "ep.gif")]) == 2
    _one_error_line(capsys)


def test_value_error_from_params_exits_2(capsys, monkeypatch):
    from hybridhrl.commands import demo

    def bad_run(args):
        from hybridhrl import default_params

        default_params("left_turn", density=-1.0)

    monkeypatch.setattr(demo, "run", bad_run)
    assert cli.main(["demo"]) == 2
    assert "density" in _one_error_line(capsys)


def test_missing_command_module_breaks_nothing_else(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "ghost", ("hybridhrl.commands.ghost", "not written yet"))
    assert cli.main(["--help"]) == 0
    assert "ghost" in capsys.readouterr().out
    assert cli.main(["demo", "--help"]) == 0
    capsys.readouterr()
    assert cli.main(["ghost"]) == 2
    assert "not available" in _one_error_line(capsys)


def test_console_script_error_has_no_traceback():
    out = subprocess.run([sys.executable, "-m", "hybridhrl.cli", "render", "--scenario", "x"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        "hybridhrl: error: argument --scenario: unknown scenario 'x'; choose one of "
        "left-turn, go-straight (see 'hybridhrl render --help')"]


def test_help_does_not_import_jax():
    code = ("import sys; from hybridhrl import cli; rc = cli.main(['--help']); "
            "assert 'jax' not in sys.modules; sys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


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


def test_ci_runs_the_readme_test_command():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    ci = (root / ".ci" / "run").read_text()
    quick = re.search(r"pip install -e '\.\[dev\]' && (pytest[^\n]*)\n", readme)
    assert quick, "README's quick start must end its test command in `pytest ...`"
    assert f"\n{quick.group(1)}\n" in ci
