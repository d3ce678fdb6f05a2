"""Subcommands of the `hybridhrl` command line; one module per command.

Each module exposes `add_arguments(parser)` and `run(args) -> int` and is imported only when
its command runs (see `hybridhrl.cli.COMMANDS`). Keep imports of JAX and friends inside
`run`, so that `--help` stays fast. This package holds the shared argument helpers.

User mistakes are reported by raising `UserError` (or ValueError from params checks);
`hybridhrl.cli.main` turns them into one line on stderr and exit code 2. A command checks
everything first (arguments, policies, checkpoints, output paths: `check_output_dir`,
`check_output_file` create nothing) and only then creates its outputs and compiles, so a
refused command leaves no file or folder behind.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

SCENARIO_CHOICES = ("left-turn", "go-straight")
SEED_MAX = 2**31 - 1  # PRNG seeds are int32 (larger ones would be silently truncated)
EPISODES_MAX = 10**6


class UserError(Exception):
    """A mistake in what the user asked for: reported in one line, exit code 2."""


# ---------------------------------------------------------------------------- argument types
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


def add_scenario_argument(parser, *, allow_both: bool, default: str | None,
                          required: bool = False):
    choices = SCENARIO_CHOICES + (("both",) if allow_both else ())
    parser.add_argument("--scenario", type=scenario_type(allow_both), default=default,
                        required=required, metavar="{" + ",".join(choices) + "}",
                        help="which scenario" + ("" if required else f" (default: {default})"))


def scenarios_of(choice: str) -> list[str]:
    """CLI scenario choice -> list of package scenario names ('left_turn', ...)."""
    names = SCENARIO_CHOICES if choice == "both" else (choice,)
    return [n.replace("-", "_") for n in names]


def int_in(low: int, high: int | None = None):
    """argparse type: an integer in [low, high] (no upper bound when `high` is None)."""

    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not an integer") from None
        if n < low or (high is not None and n > high):
            allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"{n} is out of range; must be {allowed}")
        return n

    parse.__name__ = "integer"
    return parse


def int_at_least(low: int):
    """argparse type: an integer >= `low`."""
    return int_in(low)


def seed_type():
    """argparse type: a PRNG seed, an integer in [0, 2**31 - 1]."""
    return int_in(0, SEED_MAX)


def float_in(low: float, high: float, *, low_open: bool = True):
    """argparse type: a finite float in (low, high] ([low, high] when not `low_open`)."""

    def parse(value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
        if not math.isfinite(x) or not ((low < x) if low_open else (low <= x)) or x > high:
            raise argparse.ArgumentTypeError(
                f"{value!r} is out of range; allowed {'(' if low_open else '['}{low}, {high}]")
        return x

    parse.__name__ = "number"
    return parse


def choice_type(choices, what: str):
    """argparse type: one of `choices` (an error names them all)."""

    def parse(value: str) -> str:
        if value not in choices:
            raise argparse.ArgumentTypeError(
                f"unknown {what} {value!r}; choose one of {', '.join(choices)}")
        return value

    parse.__name__ = what
    return parse


def add_cases_arguments(parser, *, what: str = "test cases",
                        seed_default: str = "the fixed test seed") -> None:
    """--episodes (how many cases, default 500 as in the paper) and --seed (their root seed)."""
    parser.add_argument("--episodes", type=int_in(1, EPISODES_MAX), default=None,
                        help=f"number of {what} (default: 500, the paper's)")
    parser.add_argument("--seed", type=seed_type(), default=None,
                        help=f"root seed of the {what} (default: {seed_default})")


DENSITY_MAX = 200.0  # [veh/km/lane]; one vehicle per 5 m of lane


def density_type():
    """argparse type: a traffic density in [0, DENSITY_MAX] veh/km/lane."""
    return float_in(0.0, DENSITY_MAX, low_open=False)


def densities_type():
    """argparse type: comma-separated densities (use with nargs='+': '30,40 50' works)."""
    one = density_type()

    def parse(value: str) -> list[float]:
        items = [v for v in value.split(",") if v.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"{value!r} holds no density")
        return [one(v.strip()) for v in items]

    parse.__name__ = "densities"
    return parse


def check_density(scenario: str, density: float | None):
    """The EnvParams of `scenario` at `density` (None: its calibrated one), the re-entry
    spacing tied to it as in the sweep; ValueError naming a bad value."""
    from hybridhrl.env.params import default_params
    from hybridhrl.evaluate.sweep import density_params

    return default_params(scenario) if density is None else density_params(scenario, density)


# ---------------------------------------------------------------------------- output paths
def _first_existing(p: Path) -> Path:
    """The nearest of `p` and its parents that exists."""
    q = p.absolute()
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def _why_not_writable(p: Path) -> str | None:
    """Why the folder `p` cannot be created or written to (None when it can)."""
    if p.exists() and not p.is_dir():
        return f"{str(p)!r} is a file, not a folder"
    base = _first_existing(p)
    if not base.is_dir():
        return f"{str(base)!r} is a file, not a folder"
    if not os.access(base, os.W_OK | os.X_OK):
        return f"no permission to write in {str(base)!r}"
    return None


def check_output_dir(path, what: str = "output folder") -> Path:
    """`path` as a folder that can be created or written to; UserError if not (a file in
    the way, no write permission). Creates nothing: call `make_dir` once all checks passed."""
    p = Path(path)
    if str(path).strip() == "":
        raise UserError(f"{what} must not be empty")
    why = _why_not_writable(p)
    if why:
        raise UserError(f"cannot create {what} {str(p)!r}: {why}")
    return p


def check_output_file(path, suffixes: tuple[str, ...], what: str = "output file") -> Path:
    """`path` as a file with one of `suffixes` whose folder exists or can be created; UserError
    if not. Creates nothing (see `make_parent`)."""
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise UserError(f"{what} {str(p)!r} must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise UserError(f"{what} {str(p)!r} is a folder")
    why = _why_not_writable(p.parent if str(p.parent) else Path("."))
    if why is None and p.exists() and not os.access(p, os.W_OK):
        why = "no permission to overwrite it"
    if why:
        raise UserError(f"cannot write {what} {str(p)!r}: {why}")
    return p


def make_dir(path) -> Path:
    """Create the (checked) folder `path` and its parents."""
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


def make_parent(path) -> Path:
    """Create the folder of the (checked) output file `path`; returns `path`."""
    make_dir(Path(path).parent)
    return Path(path)


def check_input_dir(path, what: str) -> Path:
    """`path` as an existing folder; UserError naming `what` otherwise."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{what} {str(p)!r} does not exist")
    if not p.is_dir():
        raise UserError(f"{what} {str(p)!r} is a file, not a folder")
    return p


# ---------------------------------------------------------------------------- policies
def check_policy(policy: str, scenario: str, *, ensemble: bool = False,
                 train_seed: int | None = None):
    """Load the policy `policy` (a name or a checkpoint) for `scenario`: ValueError naming the
    problem for an unknown name, a damaged checkpoint, a checkpoint of the other scenario or
    a bad seed. Loading compiles nothing."""
    from hybridhrl.evaluate.policies import POLICIES, checkpoint_file, load_policy

    path = None if policy in POLICIES else checkpoint_file(policy)
    if path is not None and path.is_file():
        from hybridhrl.agents.checkpoint import CheckpointError, read_header
        from hybridhrl.train.config import check_checkpoint_config

        try:
            config = read_header(path).get("config")
        except CheckpointError:
            config = None  # damaged: load_policy says how
        if isinstance(config, dict):
            check_checkpoint_config(path, config)
    return load_policy(policy, scenario, ensemble=ensemble, train_seed=train_seed)


def policy_scenarios(policy: str, choice: str, allow_both: bool = True) -> list[str]:
    """The scenarios to run `policy` on for the --scenario `choice`: a checkpoint under
    'both' runs on the scenario it was trained on."""
    if allow_both and choice == "both":
        from hybridhrl.evaluate.policies import checkpoint_scenario

        trained_on = checkpoint_scenario(policy)
        if trained_on is not None:
            return [trained_on]
    return scenarios_of(choice)


# ---------------------------------------------------------------------------- progress
def progress(total: int, desc: str, unit: str = "step"):
    """A tqdm progress bar on stderr (hidden when stderr is not a terminal); use it as a
    context manager so that it is closed before any error message is printed."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, file=sys.stderr,
                disable=None, dynamic_ncols=True)
