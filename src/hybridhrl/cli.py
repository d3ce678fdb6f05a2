"""The `hybridhrl` command line.

    hybridhrl demo            render a demo episode per scenario, print the throughput
    hybridhrl render ...      one episode to GIF/MP4
    hybridhrl bench ...       simulator throughput table
    hybridhrl evaluate ...    a policy on the fixed test cases, in the paper's table layout
    hybridhrl train ...       train an agent, many seeds at once
    hybridhrl tune ...        grid-search the rule thresholds on the tuning seeds
    hybridhrl sweep ...       rule success against traffic density
    hybridhrl oracle ...      which test cases a careful driver can solve, and solve safely
    hybridhrl results ...     results table (markdown) over training runs
    hybridhrl tensorboard ... export a run's curves.csv as TensorBoard events
    hybridhrl reproduce ...   the paper's tables and figures in one folder (report.md)

Adding a command: write `hybridhrl/commands/<name>.py` with `add_arguments(parser)` and
`run(args) -> int`, and add one line to `COMMANDS`. A command's module is imported only when
that command runs, so `hybridhrl --help` stays fast and a missing module breaks nothing else.

User mistakes (bad arguments, ValueError from parameter checks, unwritable paths, damaged
checkpoints) end with one line `hybridhrl: error: ...` on stderr and exit code 2, never a
traceback (set HYBRIDHRL_DEBUG=1 to see the traceback of a ValueError). Open progress bars
are closed before the line is printed.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

from hybridhrl import __version__

PROG = "hybridhrl"

# name -> (module path, one-line help). Keep help text here so `--help` imports nothing.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("hybridhrl.commands.demo",
             "render a demo episode of each scenario and print the simulator throughput"),
    "render": ("hybridhrl.commands.render", "render one episode to a GIF or MP4"),
    "bench": ("hybridhrl.commands.bench", "measure simulator throughput (env steps/s)"),
    "evaluate": ("hybridhrl.commands.evaluate",
                 "evaluate a policy on the fixed test cases (the paper's table)"),
    "train": ("hybridhrl.commands.train",
              "train an agent (hybrid2, hybrid3, ddqn, hybrid2-noheur), many seeds at once"),
    "tune": ("hybridhrl.commands.tune",
             "grid-search the rule thresholds on the tuning seeds; write a rule preset"),
    "sweep": ("hybridhrl.commands.sweep",
              "rule success against traffic density (optionally re-tuned per density)"),
    "oracle": ("hybridhrl.commands.oracle",
               "which test cases a careful driver can solve, and solve safely"),
    "results": ("hybridhrl.commands.results",
                "markdown results table over training runs and evaluation JSONs"),
    "tensorboard": ("hybridhrl.commands.tensorboard",
                    "export a training run's curves.csv as TensorBoard events"),
    "reproduce": ("hybridhrl.commands.reproduce",
                  "train and evaluate the paper's comparison; write its tables and figures"),
}


class UsageError(Exception):
    """Raised instead of argparse's print-usage-and-exit."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _entry(name: str) -> tuple[str, str]:
    value = COMMANDS[name]
    return (value, "") if isinstance(value, str) else value


def _load(name: str):
    """Import the module of command `name`; UsageError when it is not installed."""
    module_path, _ = _entry(name)
    try:
        return importlib.import_module(module_path)
    except ModuleNotFoundError as err:
        if err.name and module_path.startswith(err.name):
            raise UsageError(f"command {name!r} is not available in this version "
                             f"(no module {module_path})") from None
        raise


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only `command`'s module is imported to define its arguments."""
    parser = _Parser(prog=PROG, description="HybridHRL behavior planning at urban "
                     "intersections on a batched JAX simulator.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    for name in COMMANDS:
        _, help_text = _entry(name)
        sp = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = _load(name)
            module.add_arguments(sp)
            sp.set_defaults(_run=module.run)
    return parser


def _command_in(argv: list[str]) -> str | None:
    for token in argv:
        if not token.startswith("-"):
            return token if token in COMMANDS else None
    return None


def _close_progress_bars() -> None:
    """Close every open tqdm bar, so that an error line never lands in the middle of one."""
    tqdm = getattr(sys.modules.get("tqdm"), "tqdm", None)
    for bar in list(getattr(tqdm, "_instances", ()) or ()):
        with contextlib.suppress(Exception):  # a broken bar must not hide the error
            bar.close()


def _fail(message: str) -> int:
    _close_progress_bars()
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    from hybridhrl.commands import UserError

    try:
        parser = build_parser(_command_in(argv))
        args = parser.parse_args(argv)
        if args.command is None:
            return _fail(f"choose a command: {', '.join(COMMANDS)} (see '{PROG} --help')")
        return int(args._run(args) or 0)
    except SystemExit as exc:  # --help / --version
        return exc.code if isinstance(exc.code, int) else 0
    except (UsageError, UserError, ValueError) as err:
        if os.environ.get("HYBRIDHRL_DEBUG"):
            raise
        return _fail(str(err))
    except ImportError as err:
        return _fail(f"{err} (a package is missing: pip install 'hybridhrl[plot]')"
                     if "pip install" not in str(err) else str(err))
    except OSError as err:
        where = f"{err.filename!r}: " if getattr(err, "filename", None) else ""
        return _fail(f"{where}{err.strerror or err}")
    except KeyboardInterrupt:
        _close_progress_bars()
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
