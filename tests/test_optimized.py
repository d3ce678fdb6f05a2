"""The session compiles at XLA optimisation level 0; the pins' subprocesses at the flags the
session started with (tests/optimized.py)."""

from __future__ import annotations

import os

import optimized


def test_level_0_is_added_once_and_the_users_flags_are_remembered(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_some_flag=1")
    monkeypatch.delenv(optimized.USERS_FLAGS)
    optimized.use_test_compiler_flags()
    optimized.use_test_compiler_flags()  # again, as each xdist worker does
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_some_flag=1 --xla_backend_optimization_level=0"
    assert os.environ[optimized.USERS_FLAGS] == "--xla_cpu_some_flag=1"


def test_a_level_the_user_set_is_kept(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=2")
    monkeypatch.delenv(optimized.USERS_FLAGS)
    optimized.use_test_compiler_flags()
    assert os.environ["XLA_FLAGS"] == "--xla_backend_optimization_level=2"


def test_a_pin_script_runs_at_the_users_flags(tmp_path):
    script = tmp_path / "pin.py"
    script.write_text("import json, os, sys\n"
                      "print('noise')\n"
                      "print(json.dumps({'flags': os.environ.get('XLA_FLAGS', ''),"
                      " 'args': sys.argv[1:]}))\n")
    got = optimized.at_users_flags(script, "x")
    assert got == {"flags": os.environ[optimized.USERS_FLAGS], "args": ["--json", "x"]}


def test_a_failing_pin_script_reports_its_error(tmp_path):
    script = tmp_path / "pin.py"
    script.write_text("raise SystemExit('the pin broke')\n")
    try:
        optimized.at_users_flags(script)
    except AssertionError as err:
        assert "the pin broke" in str(err)
    else:
        raise AssertionError("a failing script was not reported")
