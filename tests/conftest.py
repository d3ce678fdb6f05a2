"""Shared test settings: a fixed, fast hypothesis profile and small shared fixtures."""

from __future__ import annotations

import os
import sys

import pytest
from hypothesis import HealthCheck, settings

# jit compilation makes the first example slow; determinism keeps CI reproducible.
settings.register_profile(
    "hybridhrl",
    deadline=None,
    max_examples=int(os.environ.get("HYPOTHESIS_MAX_EXAMPLES", "60")),
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("hybridhrl")

# Shared helpers (tests/scenes.py, tests/optimized.py) import by name from every test folder.
sys.path.insert(0, os.path.dirname(__file__))

from optimized import use_test_compiler_flags  # noqa: E402

# Before anything compiles: the session compiles at XLA optimisation level 0, the pins at the
# users' flags (tests/optimized.py says why).
use_test_compiler_flags()


@pytest.fixture(scope="session")
def layout():
    """The default intersection (lane width 3.5 m, arm length 80 m)."""
    from hybridhrl.sim.layout import make_layout

    return make_layout(3.5, 80.0, 1.0)


@pytest.fixture(scope="session", autouse=True)
def private_compilation_cache(tmp_path_factory):
    """Code under test that turns on JAX's persistent compilation cache (reproduce, evaluate)
    writes it under this test session's temporary folder, not the user's ~/.cache: a test run
    leaves the home folder as it found it and starts from cold, as CI does. Under xdist the
    workers share one folder (the session's, above each worker's own), so a program one worker
    compiled is not compiled again by the other; the variable is inherited by the processes the
    reproduction tests start."""
    from hybridhrl.evaluate.harness import CACHE_ENV

    base = tmp_path_factory.getbasetemp()
    where = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "jax-cache"
    where.mkdir(exist_ok=True)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(CACHE_ENV, str(where))
        yield


@pytest.fixture(scope="module", autouse=True)
def release_compiled_programs():
    """After each test file, drop JAX's in-memory compiled programs: a worker otherwise keeps
    every program of every file it ran (6 GB each by the end of the suite, two workers and
    the processes they start on a 24 GB machine); a program that a later file needs again is
    read from the session's persistent compilation cache, where there is one."""
    yield
    import gc

    import jax

    jax.clear_caches()
    gc.collect()
