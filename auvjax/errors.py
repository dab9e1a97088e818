"""Error types raised by auvjax.

Every failure a user can cause (bad config, bad file, diverging vehicle) is raised as
a subclass of :class:`AuvjaxError` with a message that names the offending item, so
that no raw traceback from deep inside JAX, h5py or NumPy reaches the user.
"""


class AuvjaxError(Exception):
    """Base class of all errors auvjax raises on purpose."""


class VehicleError(AuvjaxError, ValueError):
    """A vehicle description is physically impossible or malformed."""


class ConfigError(AuvjaxError, ValueError):
    """A configuration value is invalid."""


class DatasetError(AuvjaxError, ValueError):
    """A dataset file is missing, foreign, corrupt or incomplete."""


class LogError(AuvjaxError, ValueError):
    """A vehicle log (CSV/HDF5) is malformed."""


class SimulationDivergedError(AuvjaxError, FloatingPointError):
    """A simulated context left the physically plausible range or became non-finite."""

    def __init__(self, message: str, *, context: int, time_s: float, description: str = ""):
        super().__init__(message)
        self.context = context
        self.time_s = time_s
        self.description = description


class GateError(AuvjaxError, ValueError):
    """Bad input to a context gate (shape, labels, NaN, missing class)."""


class DistributedError(AuvjaxError, RuntimeError):
    """Another process of a multi-process job failed (see :func:`auvjax.distributed.primary_alone`)."""


class OutOfSpaceError(AuvjaxError, OSError):
    """The disk (or the user's quota) filled up while auvjax wrote a file; nothing partial is
    left, and a rerun of the same job resumes from what it had saved."""
