"""Several processes, one job: JAX's multi-controller mode for data-parallel gate training.

Each process (one per host, or per GPU) runs the same program on the same data; the
``data`` mesh of :func:`auvjax.gate.train.data_mesh` then spans the devices of all of them,
every step all-reduces the gradients across processes, and each process ends with the
same gate. Checkpoints are written jointly by orbax (the folder must be shared);
``history.json`` and other files are written by process 0 only (:func:`is_primary`);
work that process 0 does alone while the others wait (making the dataset, fitting a
non-neural model) goes through :func:`primary_alone`, so that its failure stops them too.
A process that fails in work they do together (a training step) ends at once through
:func:`leave_job`, which also posts why to the others through JAX's coordination service:
each process watches for that post in a thread of its own and stops at once, wherever it
waits (a gloo collective, an orbax checkpoint barrier). A collective that fails first says
so too, and :func:`peer_failure` tells that failure apart from the process's own.

``init_distributed`` is called once per process, before anything else touches JAX::

    import auvjax.distributed
    auvjax.distributed.init_distributed("10.0.0.1:1234", num_processes=2, process_id=RANK)
    try:
        gate = auvjax.gate.fit(X, y, Xv, yv, model="lstm", workdir="/shared/run")
    except Exception as err:
        traceback.print_exc()
        auvjax.distributed.leave_job(1, why=repr(err))  # the others stop at once, not in minutes

(``python -m auvjax.run`` does the same for every failure.) On SLURM (and the other
clusters ``jax.distributed.initialize`` knows), the three arguments are read from the
environment and may be left out.
"""

from __future__ import annotations

import atexit
import hashlib
import logging
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, NoReturn, TypeVar

import jax
import numpy as np

from auvjax.errors import ConfigError, DistributedError

T = TypeVar("T")
_MESSAGE_BYTES = 1024  # of process 0's error, as the others report it
_shared_failures: list[BaseException] = []  # process 0's errors that primary_alone told the others of
_STOPPED_KEY = "auvjax/stopped"  # in the coordination service's key-value store: who left the job, and why
_WATCH_MS = 1000  # one wait for that key; a normal exit waits at most this long for the watcher to end
_LEFT_KEY = "auvjax/left/{}"  # a process's last act before it ends (leave_job): process 0 waits for these
_LEADER_WAIT_S = 5.0  # at most, for the others' _LEFT_KEY posts: a peer that is gone never posts
_LEADER_GRACE_S = 0.2  # after the last post, for that peer's os._exit to end it
_leaving = threading.Event()  # set once this process leaves the job, or ends normally


def init_distributed(coordinator_address: str | None = None, num_processes: int | None = None,
                     process_id: int | None = None, heartbeat_timeout_s: int = 100) -> None:
    """Join this process to a multi-process JAX job (``jax.distributed.initialize``).

    ``coordinator_address`` is ``host:port`` of process 0. On CPUs the cross-process
    collectives are gloo's (JAX's default for CPUs has none). ``heartbeat_timeout_s`` (s,
    JAX's default 100) is how long the job's service waits for a process that has stopped
    answering, e.g. one killed outright, before it stops the others: a killed process cannot
    post why it left (:func:`leave_job`). Must come before any JAX computation: the backend
    reads the setting when it starts."""
    if isinstance(heartbeat_timeout_s, bool) or not isinstance(heartbeat_timeout_s, int) or heartbeat_timeout_s < 1:
        raise ConfigError(f"heartbeat_timeout_s must be a whole number of seconds >= 1, got {heartbeat_timeout_s!r}")
    if num_processes is not None and num_processes < 1:
        raise ConfigError(f"num_processes must be at least 1, got {num_processes}")
    if process_id is not None and num_processes is not None and not 0 <= process_id < num_processes:
        raise ConfigError(f"process_id must be in [0, {num_processes}), got {process_id}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator_address, num_processes, process_id,
                                   heartbeat_timeout_seconds=heartbeat_timeout_s)
    except (RuntimeError, ValueError) as err:
        raise ConfigError(f"could not start the distributed job: {err}") from err
    if _jax_job().num_processes > 1:  # (jax.process_count() would start the backend)
        watcher = threading.Thread(target=_watch_for_a_stopped_peer, name="auvjax-peer-watch", daemon=True)
        watcher.start()

        def stop_watching() -> None:
            # before JAX's own exit handler shuts the job down: a thread still inside the
            # service's client when Python finalises aborts the process ("exception not rethrown")
            _leaving.set()
            watcher.join(timeout=10)

        atexit.register(stop_watching)


def _jax_job():
    """JAX's state of the job: its process count and the client of its coordination service
    (JAX has no public handle on that client)."""
    from jax._src import distributed

    return distributed.global_state


def _watch_for_a_stopped_peer() -> None:
    """End this process at once when another one posts that it has left the job
    (:func:`leave_job`). Runs in a daemon thread; the wait releases the GIL."""
    while not _leaving.is_set():
        try:
            why = _jax_job().client.blocking_key_value_get(_STOPPED_KEY, _WATCH_MS)
        except Exception as err:  # noqa: BLE001  (any other error: the job, or its service, is ending)
            if "DEADLINE_EXCEEDED" in str(err):
                continue
            return
        if _leaving.is_set():  # this process's own post, or its normal end
            return
        report_stopped_peer(why)
        leave_job(2)


def report_stopped_peer(why: str) -> None:
    """Say in one line that another process of the job has stopped, and ``why``."""
    print(f"auvjax: error: another process of the job has stopped ({why}); its log says why", file=sys.stderr)


def multiprocess() -> bool:
    """Whether this process is one of several in a JAX job (never starts a backend for it)."""
    return jax.distributed.is_initialized() and jax.process_count() > 1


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


def primary_alone(what: str, work: Callable[[], T]) -> T | None:
    """Run ``work()`` in process 0 alone while the other processes wait for it to end.

    In one process this is ``work()``. In a job of several, process 0 then tells the
    others whether it went through. If it raised, they raise a :class:`DistributedError`
    that names ``what`` and process 0's error, instead of waiting in their next collective
    for a peer that has gone (JAX aborts them minutes later, with a traceback of its own).
    ``what`` reads after "while", e.g. ``"making the dataset"``. Returns ``work()``'s value
    in process 0 and None in the others."""
    if not multiprocess():
        return work()
    if not is_primary():  # (if process 0 is killed, JAX's distributed service aborts this one)
        failure = _from_primary("")
        if failure:
            raise DistributedError(f"process 0 failed while {what} ({failure}); its log has the details")
        return None
    try:
        result = work()
    except BaseException as err:
        _from_primary(f"{type(err).__name__}: {err}")
        _shared_failures.append(err)
        raise
    _from_primary("")
    return result


def _from_primary(message: str) -> str:
    """Process 0's ``message`` in every process (a collective: all of them must call it)."""
    from jax.experimental import multihost_utils

    raw = np.zeros(_MESSAGE_BYTES, np.uint8)
    encoded = message.encode()[:_MESSAGE_BYTES]
    raw[:len(encoded)] = np.frombuffer(encoded, np.uint8)
    raw = np.asarray(multihost_utils.broadcast_one_to_all(raw))
    return raw.tobytes().rstrip(b"\0").decode(errors="replace")


def known_to_all(err: BaseException) -> bool:
    """Whether every process of the job stops on ``err`` together: process 0's failure in
    :func:`primary_alone`, or the others' :class:`DistributedError` about it. Those processes
    may exit normally (JAX's shutdown barrier passes at once); any other failure is this
    process's alone, and it should :func:`leave_job`."""
    return isinstance(err, DistributedError) or any(err is e for e in _shared_failures)


def peer_failure(err: BaseException) -> bool:
    """Whether ``err`` is a collective across processes that failed (gloo's connection to a
    peer reset or closed, a peer timed out): in a job, almost always another process that
    stopped, whose own log says why."""
    return multiprocess() and "Gloo" in str(err)


def leave_job(code: int, why: str | None = None) -> NoReturn:
    """End this process of a job now, with exit status ``code``, after flushing its output.

    A process that merely exits waits in JAX's shutdown barrier for the others, for up to
    5 min, while they wait in their next collective for its share (measured: 5 min 7 s,
    then a C++ abort in every process). Ending without that barrier (``os._exit``) closes
    its gloo connections, so that the others' next collective fails at once too
    (:func:`peer_failure`). Before it ends, it posts ``why`` (e.g. its error) for the others'
    watchers, which end them at once wherever they wait: a peer in an orbax checkpoint
    barrier would otherwise wait for JAX's heartbeat timeout (measured: 103 s, then a
    C++ abort). The first post of a job stands. Process 0 leaves last (:func:`_leave_in_order`).
    ``atexit`` handlers do not run."""
    job = multiprocess()
    if job:
        _leaving.set()
        post = f"process {jax.process_index()}: {why or f'exit status {code}'}"
        try:
            _jax_job().client.key_value_set(_STOPPED_KEY, post[:_MESSAGE_BYTES])
        except Exception:  # noqa: BLE001  (another process posted first, or the service is gone)
            pass
    logging.shutdown()  # Hydra's log file among them
    sys.stdout.flush(), sys.stderr.flush()
    if job:
        _leave_in_order()
    os._exit(code)


def _leave_in_order() -> None:
    """Process 0 hosts the job's coordination service, and ending it closes the service: a
    peer still polling it then aborts (C++, status -6), even one that is itself on its way
    out. So every other process posts, as its last act, that it is leaving, and process 0
    waits for those posts (at most ``_LEADER_WAIT_S``; a peer that is gone never posts)."""
    client = _jax_job().client
    if jax.process_index() != 0:
        try:
            client.key_value_set(_LEFT_KEY.format(jax.process_index()), "1")
        except Exception:  # noqa: BLE001  (the service is gone: nothing left to wait for)
            pass
        return
    deadline = time.monotonic() + _LEADER_WAIT_S
    for peer in range(1, jax.process_count()):
        wait_ms = int(1000 * (deadline - time.monotonic()))
        if wait_ms <= 0:
            return
        try:
            client.blocking_key_value_get(_LEFT_KEY.format(peer), wait_ms)
        except Exception:  # noqa: BLE001  (the wait ran out, or the service failed the peer)
            return
    time.sleep(_LEADER_GRACE_S)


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
