"""The command line as a whole: help everywhere, the registry, one-line errors with exit code
2 whatever raises them, progress bars closed first, no JAX import for --help."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from hybridhrl import cli

from .conftest import one_error_line

TOOLS = ("demo", "render", "bench", "evaluate", "train", "tune", "sweep", "oracle", "results",
         "tensorboard")


@pytest.mark.parametrize("argv", [["--help"], *([name, "--help"] for name in cli.COMMANDS)])
def test_help_exits_zero(argv, capsys):
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: hybridhrl")



@pytest.mark.parametrize("command", ["evaluate", "render", "oracle"])
def test_every_policy_by_name_is_in_the_help_of_each_command_taking_one(command, capsys):
    """The names a --policy help lists are the registry's (the look-ahead was missing)."""
    from hybridhrl.agents.names import BUILTIN_POLICIES
    from hybridhrl.evaluate.policies import policy_names

    assert sorted(BUILTIN_POLICIES) == policy_names()
    cli.main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    policy_help = text[text.rindex("--policy NAME"):]  # its entry, not the usage line
    for name in BUILTIN_POLICIES:
        assert f" {name}" in policy_help[:200], (command, name)

def test_top_level_help_lists_every_command(capsys):
    assert set(TOOLS) <= set(cli.COMMANDS)
    cli.main(["--help"])
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert f"    {name}" in out
        assert cli.COMMANDS[name][1].split()[0] in out  # with its one-line help


@pytest.mark.parametrize("name", TOOLS)
def test_every_tool_has_a_command_module(name):
    """One module per command, with add_arguments and run, and no old `main` anywhere."""
    import importlib

    module = importlib.import_module(cli.COMMANDS[name][0])
    assert callable(module.add_arguments) and callable(module.run)
    assert not hasattr(module, "main")


@pytest.mark.parametrize("module", ["hybridhrl.evaluate.tune", "hybridhrl.evaluate.sweep",
                                    "hybridhrl.evaluate.oracle", "hybridhrl.evaluate.results",
                                    "hybridhrl.train.logs"])
def test_library_modules_hold_no_command_line(module):
    import importlib
    import inspect

    mod = importlib.import_module(module)
    assert not hasattr(mod, "main")
    source = inspect.getsource(mod)
    assert "argparse" not in source and "python -m" not in source


@pytest.mark.parametrize("argv, words", [
    (["nonsense"], "invalid choice"),
    ([], "choose a command"),
    (["--nosuch"], "unrecognized arguments"),
    (["demo", "extra"], "unrecognized arguments"),
])
def test_top_level_mistakes(argv, words, refused):
    refused(argv, words)


def test_value_error_from_params_exits_2(capsys, monkeypatch):
    from hybridhrl.commands import demo

    def bad_run(args):
        from hybridhrl import default_params

        default_params("left_turn", density=-1.0)

    monkeypatch.setattr(demo, "run", bad_run)
    assert cli.main(["demo"]) == 2
    assert "density" in one_error_line(capsys)


def test_os_error_exits_2_naming_the_file(capsys, monkeypatch):
    from hybridhrl.commands import demo

    def bad_run(args):
        Path("/nonexistent-folder/x.txt").read_text()

    monkeypatch.setattr(demo, "run", bad_run)
    assert cli.main(["demo"]) == 2
    assert "'/nonexistent-folder/x.txt': No such file or directory" in one_error_line(capsys)


def test_an_error_closes_the_progress_bar_before_its_line(capsys, monkeypatch):
    """The bar is gone (its line cleared) before the error line is printed."""
    import io

    from tqdm.auto import tqdm

    from hybridhrl.commands import demo

    screen = io.StringIO()
    opened = []

    def failing_run(args):
        bar = tqdm(total=10, file=screen, desc="work")  # not a context manager: left open
        opened.append(bar)
        bar.update(3)
        raise ValueError("bad value found half-way")

    monkeypatch.setattr(demo, "run", failing_run)
    assert cli.main(["demo"]) == 2
    assert "half-way" in one_error_line(capsys)
    assert opened and opened[0] not in getattr(tqdm, "_instances", set())
    assert opened[0].disable  # closed


def test_missing_command_module_breaks_nothing_else(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "ghost", ("hybridhrl.commands.ghost", "not written yet"))
    assert cli.main(["--help"]) == 0
    assert "ghost" in capsys.readouterr().out
    assert cli.main(["demo", "--help"]) == 0
    capsys.readouterr()
    assert cli.main(["ghost"]) == 2
    assert "not available" in one_error_line(capsys)


def test_console_script_error_has_no_traceback():
    out = subprocess.run([sys.executable, "-m", "hybridhrl.cli", "render", "--scenario", "x"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        "hybridhrl: error: argument --scenario: unknown scenario 'x'; choose one of "
        "left-turn, go-straight (see 'hybridhrl render --help')"]


def test_help_does_not_import_jax():
    """Neither `hybridhrl --help` nor any command's --help imports JAX (they stay fast)."""
    code = ("import sys, io, contextlib; from hybridhrl import cli\n"
            "for argv in [['--help']] + [[c, '--help'] for c in cli.COMMANDS]:\n"
            "    with contextlib.redirect_stdout(io.StringIO()):\n"
            "        assert cli.main(argv) == 0, argv\n"
            "    assert 'jax' not in sys.modules, argv\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("command", ["evaluate", "render", "oracle"])
def test_a_checkpoint_from_another_version_is_refused_naming_the_field(command, refused,
                                                                       ckpts):
    """A checkpoint whose config has a field this version does not know (unknown_field.ckpt:
    `future_option`) is refused by name, not loaded without it: one line, exit code 2,
    nothing written, nothing compiled."""
    line = refused([command, "--policy", ckpts / "unknown_field.ckpt"],
                   "does not know: 'future_option'")
    assert "unknown_field.ckpt" in line
