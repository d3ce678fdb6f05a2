"""hybridhrl: HybridHRL behavior planning at urban intersections on a batched JAX simulator."""

__version__ = "0.1.0"

from hybridhrl.env import (  # noqa: E402
    AutoReset,
    EnvConfig,
    EnvParams,
    IntersectionEnv,
    default_params,
    make_env,
    replace_params,
)

try:  # Gymnasium is an optional extra: register the ids when it is installed.
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover
    pass
else:
    from hybridhrl.env.gym_registration import register_envs as _register_envs

    _register_envs()

__all__ = [
    "AutoReset",
    "EnvConfig",
    "EnvParams",
    "IntersectionEnv",
    "__version__",
    "default_params",
    "make_env",
    "replace_params",
]
