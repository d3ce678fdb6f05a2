"""The Stable-Baselines3 example runs end to end (only when SB3 is installed)."""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed "
                    "(pip install -e '.[sb3]'); the SB3 example test is skipped")

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "examples" / "sb3_left_turn_behavior.py"


def test_sb3_example_runs():
    spec = importlib.util.spec_from_file_location("sb3_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sb3_example"] = module
    spec.loader.exec_module(module)
    result = module.main(["--timesteps", "1500", "--episodes", "3"])
    assert 0.0 <= result["dqn_success"] <= 1.0
    assert 0.0 <= result["rule_success"] <= 1.0
