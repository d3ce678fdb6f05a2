"""LEGACY_WORLD reproduces the world before human-like drivers bit for bit (at the users'
compiler flags, in a subprocess: tests/optimized.py)."""

from __future__ import annotations

from pathlib import Path

import legacy_reference as ref
import numpy as np
import pytest

from hybridhrl.env.params import LEGACY_WORLD, default_params


@pytest.fixture(scope="module")
def stored():
    with np.load(ref.PATH) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def computed():
    from optimized import at_users_flags

    return at_users_flags(Path(ref.__file__))


@pytest.mark.parametrize("scenario", ref.SCENARIOS)
def test_legacy_world_reproduces_the_stored_trajectories(stored, computed, scenario):
    names = sorted(k for k in stored if k.startswith(f"{scenario}/"))
    assert names == sorted(k for k in computed if k.startswith(f"{scenario}/"))
    for name in names:
        got = np.asarray(computed[name], dtype=stored[name].dtype)
        np.testing.assert_array_equal(got, stored[name], err_msg=name)


def test_the_default_world_is_not_the_legacy_one(stored):
    got = ref.trajectories("go_straight", 0, default_params("go_straight", **ref.SCENES[
        "go_straight"]))
    assert not np.array_equal(got["bg_s"], stored["go_straight/0/bg_s"])
    assert set(LEGACY_WORLD) <= set(__import__("hybridhrl.env.params", fromlist=["x"])
                                    .param_names())


def test_legacy_scenes_are_the_stored_reference_scenes():
    from hybridhrl.env.params import LEGACY_SCENES

    for scenario, scene in ref.SCENES.items():
        assert {k: LEGACY_SCENES[scenario][k] for k in scene} == scene
