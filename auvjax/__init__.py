"""auvjax: differentiable multi-context models of underwater vehicles in JAX.

Importing auvjax enables 64-bit floats in JAX: the physics (simulation and system
identification) runs in float64 by default so that 40,000 s integrations keep their
time and state precision. The neural gates cast their inputs and parameters to
float32 explicitly.
"""

import jax

jax.config.update("jax_enable_x64", True)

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
]
