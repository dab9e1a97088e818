"""Atomic writes of the small text outputs (reports, results, tables, vehicle YAML) and of
pickled estimators.

A job killed while writing leaves the previous file or the new one, never a truncated
one: reruns resume from these files, and users load them."""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import os
import pickle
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


def write_pickle_atomic(path: str | Path, obj: Any) -> Path:
    """Pickle ``obj`` to ``path`` as :func:`write_text_atomic` writes text, streamed into the
    file (no second copy of a gigabyte forest in memory)."""
    path = Path(path)
    with _replaced(path) as tmp, open(tmp, "wb") as f:
        pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
    return path


def read_pickle(path: str | Path) -> Any:
    """What :func:`write_pickle_atomic` wrote, streamed from the file."""
    with open(path, "rb") as f:
        return pickle.load(f)


def write_csv_atomic(path: str | Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """A CSV file (header, then rows) written atomically, as :func:`write_text_atomic`."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return write_text_atomic(path, buf.getvalue())
