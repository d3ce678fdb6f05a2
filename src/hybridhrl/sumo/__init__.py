"""Our intersection in SUMO traffic: an evaluation backend, not a training world.

    pip install 'hybridhrl[sumo]'         # eclipse-sumo, libsumo, sumolib (pinned)
    hybridhrl evaluate --backend sumo --scenario left-turn --policy rule

`network` builds the intersection with SUMO's netconvert from our layout; `world` runs one
libsumo simulation per process (reloaded per episode) with SUMO's traffic around our ego, whose
bicycle model we step and place into SUMO every 0.1 s; `rollout` evaluates any policy on the
same seeded test cases as `hybridhrl.evaluate` and returns the same result document.

This layer sits above `evaluate` (it reuses its records, metrics and seeds); only commands and
the report import it, and only when SUMO is asked for, so a base install never imports libsumo.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

INSTALL_HINT = "pip install 'hybridhrl[sumo]'"


class SumoUnavailable(RuntimeError):
    """The `sumo` extra is not installed."""


class SumoError(RuntimeError):
    """SUMO refused or failed (netconvert, loading, a TraCI command); one line."""


def sumo_home() -> Path:
    """SUMO_HOME of the eclipse-sumo wheel; SumoUnavailable naming the extra when missing."""
    try:
        import sumo  # the eclipse-sumo wheel
    except ImportError:
        raise SumoUnavailable(f"SUMO is not installed: {INSTALL_HINT}") from None
    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> str:
    """Path of a SUMO tool of the wheel (netconvert, sumo)."""
    exe = sumo_home() / "bin" / (name + (".exe" if sys.platform == "win32" else ""))
    if not exe.exists():
        raise SumoUnavailable(f"the SUMO wheel has no {name}: {INSTALL_HINT}")
    return str(exe)


def libsumo():
    """The libsumo module (SUMO in this process); SumoUnavailable naming the extra."""
    os.environ.setdefault("SUMO_HOME", str(sumo_home()))
    try:
        import libsumo as lib
    except ImportError:
        raise SumoUnavailable(f"libsumo is not installed: {INSTALL_HINT}") from None
    return lib


def available() -> bool:
    """Whether the `sumo` extra is installed (imports nothing heavy)."""
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in ("sumo", "libsumo"))
