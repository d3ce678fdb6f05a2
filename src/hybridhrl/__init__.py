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
