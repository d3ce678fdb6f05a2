"""The tests' compiler setting, and the bit-for-bit pins that run at the users' one.

Most test time is XLA compilation, and most of that is LLVM optimising code that a test runs
for a fraction of a second. So the test session compiles at XLA's backend optimisation level
0 (`use_test_compiler_flags`, called by tests/conftest.py before anything compiles): about a
third less compile time (docs/benchmarks.md, "The test command"). Level 0 also changes the
last bits of some floating-point results, which every behaviour test tolerates but a pin must
not: the pins (the rule's 500 cases, the training run, the legacy world, the v1 metrics) guard
the numbers users get, so each computes its values in a subprocess at the flags the session
started with (`at_users_flags`) and compares them there bit for bit.

A session started with its own `--xla_backend_optimization_level` in XLA_FLAGS keeps it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

TEST_FLAG = "--xla_backend_optimization_level"
TEST_LEVEL = 0
USERS_FLAGS = "HYBRIDHRL_USERS_XLA_FLAGS"  # XLA_FLAGS as the session found them


def use_test_compiler_flags() -> None:
    """Remember the session's XLA_FLAGS and add optimisation level 0 unless a level is set.
    Idempotent (xdist workers inherit the controller's environment and call it again)."""
    flags = os.environ.get("XLA_FLAGS", "")
    os.environ.setdefault(USERS_FLAGS, flags)
    if TEST_FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {TEST_FLAG}={TEST_LEVEL}".strip()


def at_users_flags(script: Path, *args: str, timeout: float = 900.0):
    """Run `python script --json args` at the session's original XLA flags and return the
    JSON document it prints as its last stdout line; its stderr tail on failure."""
    env = dict(os.environ, XLA_FLAGS=os.environ.get(USERS_FLAGS, ""))
    done = subprocess.run([sys.executable, str(script), "--json", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)
    if done.returncode != 0:
        raise AssertionError(f"{script.name} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])
