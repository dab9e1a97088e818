"""Atomic writes of the small text outputs (reports, results, tables, vehicle YAML) and of
pickled estimators.

A job killed while writing leaves the previous file or the new one, never a truncated
one: reruns resume from these files, and users load them. A full disk leaves neither a
partial file nor a traceback: :class:`~auvjax.errors.OutOfSpaceError`, naming the file.

An estimator pickled or read here is remembered (weakly: the record goes with the object),
so that a second save of it, unchanged, hard-links the first file instead of writing
gigabytes again (:func:`write_pickle_atomic` with ``link_unchanged``)."""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import os
import pickle
import weakref
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from auvjax.errors import OutOfSpaceError

DISK_FULL = frozenset({errno.ENOSPC, errno.EDQUOT})  # no space left, quota exceeded


def disk_full_message(exc: BaseException, path: str | Path | None = None) -> str | None:
    """A one-line message if ``exc``, or an error it was raised from, is a full disk or quota."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:
            where = path if path is not None else exc.filename
            return (f"could not write {where if where is not None else 'a file'}: {exc.strerror or exc}; "
                    "free some space there and run the same command again (a job resumes from what it saved)")
        exc = exc.__cause__ or exc.__context__
    return None


@contextlib.contextmanager
def _replaced(path: Path) -> Iterator[Path]:
    """A temporary file next to ``path`` to write, renamed onto ``path`` when the block ends.
    If writing fails, the temporary file is deleted (a half-written gigabyte pickle must not
    fill the disk further) and a full disk is an :class:`OutOfSpaceError` naming ``path``."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        message = disk_full_message(exc, path) if isinstance(exc, Exception) else None
        if message is not None:
            raise OutOfSpaceError(message) from None
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file next to it and a rename."""
    path = Path(path)
    with _replaced(path) as tmp:
        tmp.write_text(text)
    return path


def write_pickle_atomic(path: str | Path, obj: Any, *, link_unchanged: bool = False) -> Path:
    """Pickle ``obj`` to ``path`` as :func:`write_text_atomic` writes text, streamed into the
    file (no second copy of a gigabyte forest in memory). With ``link_unchanged``, a file that
    this process pickled ``obj`` to or read it from, still that file, is hard-linked to ``path``
    instead, if ``obj`` is unchanged since: its type and every attribute the very object they
    were (a fit or ``set_params`` after it makes a new pickle)."""
    path = Path(path)
    with _replaced(path) as tmp:
        if not (link_unchanged and _link_pickled(obj, tmp)):
            with open(tmp, "wb") as f:
                pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
    _remember(obj, path)
    return path


def read_pickle(path: str | Path) -> Any:
    """What :func:`write_pickle_atomic` wrote, streamed from the file."""
    with open(path, "rb") as f:
        obj = pickle.load(f)
    _remember(obj, Path(path))
    return obj


# id(obj) -> (a weak reference to obj, [(file, its stat signature, obj's fingerprint then)])
_pickled: dict[int, tuple[weakref.ref, list[tuple[Path, tuple, tuple]]]] = {}


def _signature(path: Path) -> tuple | None:
    """What tells a file from its replacement (the writers here never change a file in place)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def _fingerprint(obj: Any) -> tuple:
    """The type and the identity of each attribute: a refit or ``set_params`` changes it."""
    return type(obj), tuple((k, id(v)) for k, v in getattr(obj, "__dict__", {}).items())


def _remember(obj: Any, path: Path) -> None:
    key = id(obj)
    entry = _pickled.get(key)
    if entry is None or entry[0]() is not obj:
        try:
            ref = weakref.ref(obj, lambda _, key=key: _pickled.pop(key, None))
        except TypeError:  # (lists, dicts: not weakly referable, and not what is saved twice)
            return
        entry = _pickled[key] = (ref, [])
    files = [f for f in entry[1] if f[0] != path.absolute() and _signature(f[0]) == f[1]]
    entry[1][:] = [*files[-3:], (path.absolute(), _signature(path), _fingerprint(obj))]


def _link_pickled(obj: Any, target: Path) -> bool:
    """Hard-link to ``target`` a file that holds ``obj``'s pickle as it is now; True if linked."""
    entry = _pickled.get(id(obj))
    if entry is None or entry[0]() is not obj:
        return False
    now = _fingerprint(obj)
    for source, signature, fingerprint in reversed(entry[1]):
        if fingerprint != now or _signature(source) != signature:
            continue
        target.unlink(missing_ok=True)  # (a killed run's temporary file)
        try:
            os.link(source, target)
        except OSError:  # another file system, or no hard links on this one
            continue
        return True
    return False


def write_csv_atomic(path: str | Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """A CSV file (header, then rows) written atomically, as :func:`write_text_atomic`."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return write_text_atomic(path, buf.getvalue())
