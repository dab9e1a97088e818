"""auvjax: differentiable multi-context models of underwater vehicles in JAX.

Importing auvjax enables 64-bit floats in JAX: the physics (simulation and system
identification) runs in float64 by default so that 40,000 s integrations keep their
time and state precision. The neural gates cast their inputs and parameters to
float32 explicitly.

:func:`enable_compilation_cache` keeps compiled XLA programs on disk; the command-line
entry points turn it on, so a second run of a job skips most of its compilation.
"""

import os

import jax

jax.config.update("jax_enable_x64", True)


def enable_compilation_cache(path: str | os.PathLike | None = None, min_compile_time_s: float = 0.2,
                             max_size_bytes: int = 2 << 30, export: bool = False) -> str | None:
    """Turn on JAX's persistent compilation cache; returns its folder (None: left off).

    The folder is ``path``, else ``$AUVJAX_COMPILATION_CACHE``, else
    ``~/.cache/auvjax/xla``; ``AUVJAX_COMPILATION_CACHE=off`` leaves the cache off, and a
    ``JAX_COMPILATION_CACHE_DIR`` the user set is kept. Programs that compiled in less
    than ``min_compile_time_s`` are not stored; beyond ``max_size_bytes`` the least
    recently used are evicted (under a file lock, so parallel jobs can share the
    folder). A cached program is the same program, so results do not change; only the
    compile time goes. ``export`` also sets the ``JAX_*`` variables (where unset), so
    that worker processes started later (a sweep's launcher) use the same cache."""
    if path is None:
        if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
            return os.environ["JAX_COMPILATION_CACHE_DIR"]
        path = os.environ.get("AUVJAX_COMPILATION_CACHE", os.path.join("~", ".cache", "auvjax", "xla"))
        if str(path).lower() in ("", "0", "off", "false", "none"):
            return None
    path = os.path.expanduser(os.fspath(path))
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_time_s)
    jax.config.update("jax_compilation_cache_max_size", int(max_size_bytes))
    if export:
        for name, value in (("JAX_COMPILATION_CACHE_DIR", path),
                            ("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", min_compile_time_s),
                            ("JAX_COMPILATION_CACHE_MAX_SIZE", int(max_size_bytes))):
            os.environ.setdefault(name, str(value))
    return path


__version__ = "0.1.0"

from auvjax.errors import (  # noqa: E402
    AuvjaxError,
    ConfigError,
    DatasetError,
    GateError,
    LogError,
    SimulationDivergedError,
    VehicleError,
)

__all__ = [
    "AuvjaxError",
    "ConfigError",
    "DatasetError",
    "GateError",
    "LogError",
    "SimulationDivergedError",
    "VehicleError",
    "__version__",
    "enable_compilation_cache",
]
