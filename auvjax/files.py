"""Atomic writes of the small text outputs (reports, results, tables, vehicle YAML) and of
pickled estimators.

A job killed while writing leaves the previous file or the new one, never a truncated
one: reruns resume from these files, and users load them."""

from __future__ import annotations

import csv
import io
import os
import pickle
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file next to it and a rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_pickle_atomic(path: str | Path, obj: Any) -> Path:
    """Pickle ``obj`` to ``path`` as :func:`write_text_atomic` writes text, streamed into the
    file (no second copy of a gigabyte forest in memory)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)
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
