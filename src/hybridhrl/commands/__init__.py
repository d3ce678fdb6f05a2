"""Subcommands of the `hybridhrl` command line; one module per command.

Each module exposes `add_arguments(parser)` and `run(args) -> int` and is imported only when
its command runs (see `hybridhrl.cli.COMMANDS`). Keep imports of JAX and friends inside
`run`, so that `--help` stays fast. This package holds the shared argument helpers.

User mistakes are reported by raising `UserError` (or ValueError from params checks, or
OSError for files); `hybridhrl.cli.main` turns them into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

SCENARIO_CHOICES = ("left-turn", "go-straight")


class UserError(Exception):
    """A mistake in what the user asked for: reported in one line, exit code 2."""


def scenario_type(allow_both: bool):
    """argparse type: 'left-turn' / 'go-straight' (underscores accepted), maybe 'both'."""
    choices = SCENARIO_CHOICES + (("both",) if allow_both else ())

    def parse(value: str) -> str:
        v = value.strip().lower().replace("_", "-")
        if v not in choices:
            raise argparse.ArgumentTypeError(
                f"unknown scenario {value!r}; choose one of {', '.join(choices)}")
        return v

    parse.__name__ = "scenario"
    return parse


def add_scenario_argument(parser, *, allow_both: bool, default: str):
    choices = SCENARIO_CHOICES + (("both",) if allow_both else ())
    parser.add_argument("--scenario", type=scenario_type(allow_both), default=default,
                        metavar="{" + ",".join(choices) + "}",
                        help=f"which scenario (default: {default})")


def scenarios_of(choice: str) -> list[str]:
    """CLI scenario choice -> list of package scenario names ('left_turn', ...)."""
    names = SCENARIO_CHOICES if choice == "both" else (choice,)
    return [n.replace("-", "_") for n in names]


def int_at_least(low: int):
    """argparse type: an integer >= `low`."""

    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not an integer") from None
        if n < low:
            raise argparse.ArgumentTypeError(f"{n} is out of range; must be >= {low}")
        return n

    parse.__name__ = "integer"
    return parse


def float_in(low: float, high: float):
    """argparse type: a finite float in (low, high]."""

    def parse(value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
        if not (low < x <= high):
            raise argparse.ArgumentTypeError(f"{x} is out of range; allowed ({low}, {high}]")
        return x

    parse.__name__ = "number"
    return parse


def writable_dir(path) -> Path:
    """Create `path` if needed and check that files can be written there (UserError if not)."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot create output folder {str(p)!r}: {err.strerror}") from None
    if not p.is_dir() or not os.access(p, os.W_OK | os.X_OK):
        raise UserError(f"output folder {str(p)!r} is not writable")
    return p


def writable_file(path, suffixes: tuple[str, ...]) -> Path:
    """Check that `path` has one of `suffixes` and that its folder exists or can be created."""
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise UserError(f"output file {str(p)!r} must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise UserError(f"output file {str(p)!r} is a folder")
    writable_dir(p.parent if str(p.parent) else ".")
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"output file {str(p)!r} is not writable")
    return p


def progress(total: int, desc: str):
    """A tqdm progress bar on stderr (hidden when stderr is not a terminal)."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False, file=sys.stderr,
                disable=None, dynamic_ncols=True)
