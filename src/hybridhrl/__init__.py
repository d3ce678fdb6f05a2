"""hybridhrl: HybridHRL behavior planning at urban intersections on a batched JAX simulator."""

import importlib as _importlib

__version__ = "0.1.0"

# The environment API is re-exported lazily (PEP 562), so that `import hybridhrl` and
# `hybridhrl --help` do not pay for importing JAX.
_ENV_EXPORTS = (
    "AutoReset",
    "EnvConfig",
    "EnvParams",
    "IntersectionEnv",
    "default_params",
    "make_env",
    "replace_params",
)
_SUBPACKAGES = ("agents", "env", "evaluate", "scenarios", "sim", "train")

try:  # Gymnasium is an optional extra: register the ids when it is installed.
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover
    pass
else:
    from hybridhrl.env.gym_registration import register_envs as _register_envs

    _register_envs()

__all__ = [*_ENV_EXPORTS, "__version__"]


def __getattr__(name):
    if name in _ENV_EXPORTS:
        return getattr(_importlib.import_module("hybridhrl.env"), name)
    if name in _SUBPACKAGES:
        return _importlib.import_module(f"hybridhrl.{name}")
    raise AttributeError(f"module 'hybridhrl' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_ENV_EXPORTS])
