"""Several processes, one job: JAX's multi-controller mode for data-parallel gate training.

Each process (one per host, or per GPU) runs the same program on the same data; the
``data`` mesh of :func:`auvjax.gate.train.data_mesh` then spans the devices of all of them,
every step all-reduces the gradients across processes, and each process ends with the
same gate. Checkpoints are written jointly by orbax (the folder must be shared);
``history.json`` and other files are written by process 0 only (:func:`is_primary`).

``init_distributed`` is called once per process, before anything else touches JAX::

    import auvjax.distributed
    auvjax.distributed.init_distributed("10.0.0.1:1234", num_processes=2, process_id=RANK)
    gate = auvjax.gate.fit(X, y, Xv, yv, model="lstm", workdir="/shared/run")

On SLURM (and the other clusters ``jax.distributed.initialize`` knows), the three
arguments are read from the environment and may be left out.
"""

from __future__ import annotations

import hashlib
from typing import Any

import jax
import numpy as np

from auvjax.errors import ConfigError


def init_distributed(coordinator_address: str | None = None, num_processes: int | None = None,
                     process_id: int | None = None) -> None:
    """Join this process to a multi-process JAX job (``jax.distributed.initialize``).

    ``coordinator_address`` is ``host:port`` of process 0. On CPUs the cross-process
    collectives are gloo's (JAX's default for CPUs has none). Must come before any JAX
    computation: the backend reads the setting when it starts."""
    if num_processes is not None and num_processes < 1:
        raise ConfigError(f"num_processes must be at least 1, got {num_processes}")
    if process_id is not None and num_processes is not None and not 0 <= process_id < num_processes:
        raise ConfigError(f"process_id must be in [0, {num_processes}), got {process_id}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator_address, num_processes, process_id)
    except (RuntimeError, ValueError) as err:
        raise ConfigError(f"could not start the distributed job: {err}") from err


def multiprocess() -> bool:
    """Whether this process is one of several in a JAX job."""
    return jax.process_count() > 1


def is_primary() -> bool:
    """Whether this process writes the job's files (process 0)."""
    return jax.process_index() == 0


def global_put(tree: Any, sharding) -> Any:
    """``jax.device_put(tree, sharding)`` for a ``sharding`` that may span several processes.

    Every process passes the whole (same) value; each leaf becomes a global array of which
    this process holds its devices' slices. Leaves that already are global arrays are
    kept. (``jax.device_put`` gives arrays here that orbax cannot save.)"""
    if not multiprocess():
        return jax.device_put(tree, sharding)

    def put(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return x
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])

    return jax.tree.map(put, tree)


def local_replica(tree: Any) -> Any:
    """This process's copy of replicated global arrays (unchanged in one process)."""
    if not multiprocess():
        return tree
    return jax.tree.map(lambda x: x.addressable_data(0) if isinstance(x, jax.Array) else x, tree)


def sync_processes(tag: str) -> None:
    """Wait until every process of the job has reached the point named ``tag`` (a no-op in one)."""
    if multiprocess():
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(tag)


def check_same_on_all(value: str, what: str) -> None:
    """Raise a :class:`ConfigError` in every process unless all of them pass the same ``value``."""
    if not multiprocess():
        return
    from jax.experimental import multihost_utils

    digest = np.frombuffer(hashlib.sha256(value.encode()).digest()[:4], np.uint32)
    everyone = np.asarray(multihost_utils.process_allgather(digest)).reshape(-1)
    if (everyone != everyone[0]).any():
        raise ConfigError(f"the {jax.process_count()} processes of the job have different {what}; "
                          f"this one has {value}")


def process_local_checkpointing() -> dict[str, Any]:
    """Keyword arguments for an orbax checkpointer that this process uses alone (a saved
    gate, its own arrays): without them orbax waits for the job's other processes."""
    if not multiprocess():
        return {}
    import orbax.checkpoint as ocp

    me = jax.process_index()
    return {"multiprocessing_options": ocp.options.MultiprocessingOptions(primary_host=me, active_processes={me})}


def label_process_logs(logger: str = "auvjax") -> None:
    """Prefix the log lines of the processes after the first with ``[process k]`` (they share
    the job's log file)."""
    import logging

    if multiprocess() and not is_primary():
        tag = f"[process {jax.process_index()}] "

        def label(record: logging.LogRecord) -> bool:
            record.msg = tag + str(record.msg)
            return True

        logging.getLogger(logger).addFilter(label)
