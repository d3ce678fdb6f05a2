"""Functional environment over the simulator: reset/step, observation, events, reward.

Names are imported lazily (PEP 562) so that importing a light submodule such as
`hybridhrl.env.gym_registration` does not import JAX.
"""

import importlib as _importlib

_EXPORTS = {
    "ACTION_SIZE": "hybridhrl.env.env",
    "IntersectionEnv": "hybridhrl.env.env",
    "layout_of": "hybridhrl.scenarios.base",
    "make_env": "hybridhrl.env.env",
    "EnvConfig": "hybridhrl.env.params",
    "EnvParams": "hybridhrl.env.params",
    "default_params": "hybridhrl.env.params",
    "replace_params": "hybridhrl.env.params",
    "EnvState": "hybridhrl.env.state",
    "AutoReset": "hybridhrl.env.wrappers",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(_importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'hybridhrl.env' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_EXPORTS])
