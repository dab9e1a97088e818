"""The HDF5 dataset contract: atomic write, validated read.

Layout (``FORMAT = "auvjax.dataset"``, ``FORMAT_VERSION = 1``):

| item                         | content                                           |
|------------------------------|---------------------------------------------------|
| ``/states``                  | float64 (C, T, F)                                 |
| ``/states`` attr ``columns`` | JSON list of the F column names (``COLUMNS``)     |
| ``/labels``                  | int64 (C,) class of each context                  |
| ``/descriptions``            | UTF-8 str (C,) readable context descriptions      |
| ``/time``                    | float64 (T,) sample times, s                      |
| ``/params/...``              | each context's planar parameters, leading axis C  |
| ``/contexts/...``            | kind, damping_scale (C, 3), thruster_gain (C, n)  |
| ``/excitation/...``          | amplitude (C, n), period and phase0 (C, S, n)     |
| root attributes              | ``sample_rate_hz``, ``seed``, ``config`` (YAML),  |
|                              | ``auvjax_version``, ``format``, ``format_version``,|
|                              | ``cache_key`` (hash of the generating config)     |

Writes go to a temporary file in the target's folder and are renamed into place, so
an interrupted write never leaves a truncated file at the target path. Reading a
foreign, corrupt or incomplete file raises :class:`~auvjax.errors.DatasetError`
naming the file and what is wrong.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from auvjax import __version__
from auvjax.errors import DatasetError

FORMAT = "auvjax.dataset"
FORMAT_VERSION = 1
REQUIRED_COLUMNS = ("u", "v", "r", "udot", "vdot", "rdot", "x", "y", "psi")


@dataclass
class Dataset:
    """Simulated trajectories of C contexts, T samples and F columns.

    Attributes:
        states: (C, T, F) array; ``columns`` names the last axis.
        columns: column names, e.g. ``u v r udot vdot rdot x y psi th1 th2 th3 tau_X ...``.
        labels: (C,) class index of each context.
        descriptions: (C,) readable description of each context.
        time: (T,) sample times, s.
        sample_rate_hz: sample rate, Hz.
        seed: seed the data was drawn with.
        config: the resolved generating config, as YAML text.
        params: nested mapping of per-context parameter arrays (leading axis C).
        contexts: per-context table entries (kind, damping_scale, thruster_gain).
        excitation: per-context excitation arrays.
        made_by: JSON text, what generated it (:func:`auvjax.provenance.made_by`: the machine and
            the code); ``""`` in files made before it was recorded.
    """

    states: np.ndarray
    columns: list[str]
    labels: np.ndarray
    descriptions: list[str]
    time: np.ndarray
    sample_rate_hz: float
    seed: int
    config: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    contexts: dict[str, Any] = field(default_factory=dict)
    excitation: dict[str, Any] = field(default_factory=dict)
    cache_key: str = ""
    made_by: str = ""

    @property
    def num_contexts(self) -> int:
        return self.states.shape[0]

    def column(self, name: str) -> np.ndarray:
        """(C, T) values of one column."""
        return self.states[..., self._index(name)]

    def features(self, names: Sequence[str]) -> np.ndarray:
        """(C, T, len(names)) values of the named columns, in that order."""
        return self.states[..., [self._index(n) for n in names]]

    def _index(self, name: str) -> int:
        try:
            return self.columns.index(name)
        except ValueError:
            raise DatasetError(f"unknown column {name!r}; columns: {self.columns}") from None

    def subset(self, contexts: Sequence[int] | np.ndarray) -> Dataset:
        """The dataset restricted to some contexts (by position)."""
        idx = np.asarray(contexts)
        take = lambda tree: {k: take(v) if isinstance(v, dict) else np.asarray(v)[idx]  # noqa: E731
                             for k, v in tree.items()}
        return Dataset(self.states[idx], list(self.columns), self.labels[idx],
                       [self.descriptions[i] for i in idx], self.time, self.sample_rate_hz,
                       self.seed, self.config, take(self.params), take(self.contexts),
                       take(self.excitation), self.cache_key)


def _write_tree(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    for key, value in tree.items():
        if isinstance(value, Mapping):
            _write_tree(group.create_group(key), value)
        else:
            arr = np.asarray(value)
            if arr.dtype.kind in "UO":
                group.create_dataset(key, data=arr.astype(object), dtype=h5py.string_dtype())
            else:
                group.create_dataset(key, data=arr)


def _read_tree(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            out[key] = _read_tree(item)
        elif h5py.check_string_dtype(item.dtype) is not None:
            out[key] = np.asarray(item.asstr()[()], dtype=object)
        else:
            out[key] = item[()]
    return out


def write_dataset(path: str | Path, ds: Dataset) -> Path:
    """Write ``ds`` to ``path`` atomically (temporary file + rename). Returns the path."""
    path = Path(path)
    _validate(ds, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["auvjax_version"] = __version__
            f.attrs["sample_rate_hz"] = float(ds.sample_rate_hz)
            f.attrs["seed"] = int(ds.seed)
            f.attrs["config"] = ds.config
            f.attrs["cache_key"] = ds.cache_key
            f.attrs["made_by"] = ds.made_by
            states = f.create_dataset("states", data=np.asarray(ds.states, dtype=np.float64),
                                      chunks=True)
            states.attrs["columns"] = json.dumps(list(ds.columns))
            f.create_dataset("labels", data=np.asarray(ds.labels, dtype=np.int64))
            f.create_dataset("descriptions", data=np.asarray(ds.descriptions, dtype=object),
                             dtype=h5py.string_dtype())
            f.create_dataset("time", data=np.asarray(ds.time, dtype=np.float64))
            for name in ("params", "contexts", "excitation"):
                _write_tree(f.create_group(name), getattr(ds, name))
            f.flush()
        with open(tmp, "rb") as fh:  # the data is on disk before the rename makes it visible
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
        os.replace(tmp, path)
    except OSError as exc:  # disk full, quota, permissions: a clear error, no partial file
        Path(tmp).unlink(missing_ok=True)
        raise DatasetError(f"could not write the dataset {path}: {exc.strerror or exc} "
                           f"(about {np.asarray(ds.states).nbytes / 1e6:.0f} MB)") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _validate(ds: Dataset, where: str) -> None:
    s = np.asarray(ds.states)
    if s.ndim != 3:
        raise DatasetError(f"{where}: /states must be 3-D (contexts, time, columns), got shape {s.shape}")
    C, T, F = s.shape
    if len(ds.columns) != F:
        raise DatasetError(f"{where}: {len(ds.columns)} column names for {F} state columns")
    missing = [c for c in REQUIRED_COLUMNS if c not in ds.columns]
    if missing:
        raise DatasetError(f"{where}: required columns missing: {missing}")
    if np.asarray(ds.labels).shape != (C,):
        raise DatasetError(f"{where}: /labels must have shape ({C},), got {np.asarray(ds.labels).shape}")
    if len(ds.descriptions) != C:
        raise DatasetError(f"{where}: {len(ds.descriptions)} descriptions for {C} contexts")
    if np.asarray(ds.time).shape != (T,):
        raise DatasetError(f"{where}: /time must have shape ({T},), got {np.asarray(ds.time).shape}")
    if T > 1 and not np.all(np.diff(ds.time) > 0):
        raise DatasetError(f"{where}: /time is not strictly increasing")
    if not np.isfinite(s).all():
        c, t, k = np.argwhere(~np.isfinite(s))[0]
        raise DatasetError(f"{where}: /states has a non-finite value (context {c}, sample {t}, "
                           f"column {ds.columns[k]!r})")
    if not ds.sample_rate_hz > 0:
        raise DatasetError(f"{where}: sample_rate_hz must be positive, got {ds.sample_rate_hz}")


def read_dataset(path: str | Path) -> Dataset:
    """Read and validate a dataset written by :func:`write_dataset`."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such dataset file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DatasetError(f"{path}: not a readable HDF5 file (truncated, corrupt or another "
                           f"format): {exc}") from None
    try:
        with f:
            fmt = f.attrs.get("format")
            if fmt != FORMAT:
                raise DatasetError(f"{path}: not an auvjax dataset (attribute 'format' is "
                                   f"{fmt!r}, expected {FORMAT!r})")
            version = int(f.attrs.get("format_version", -1))
            if version != FORMAT_VERSION:
                raise DatasetError(f"{path}: dataset format version {version} is not supported "
                                   f"(this auvjax reads version {FORMAT_VERSION})")
            for name in ("states", "labels", "descriptions", "time"):
                if name not in f:
                    raise DatasetError(f"{path}: incomplete dataset: /{name} is missing")
            for name in ("sample_rate_hz", "seed"):
                if name not in f.attrs:
                    raise DatasetError(f"{path}: incomplete dataset: root attribute {name!r} is missing")
            try:
                columns = json.loads(f["states"].attrs["columns"])
            except (KeyError, TypeError, json.JSONDecodeError):
                raise DatasetError(f"{path}: /states has no valid 'columns' attribute "
                                   f"(a JSON list of names)") from None
            if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
                raise DatasetError(f"{path}: /states 'columns' must be a JSON list of strings")
            ds = Dataset(
                states=f["states"][()],
                columns=columns,
                labels=f["labels"][()],
                descriptions=[str(d) for d in f["descriptions"].asstr()[()]],
                time=f["time"][()],
                sample_rate_hz=float(f.attrs["sample_rate_hz"]),
                seed=int(f.attrs["seed"]),
                config=str(f.attrs.get("config", "")),
                params=_read_tree(f["params"]) if "params" in f else {},
                contexts=_read_tree(f["contexts"]) if "contexts" in f else {},
                excitation=_read_tree(f["excitation"]) if "excitation" in f else {},
                cache_key=str(f.attrs.get("cache_key", "")),
                made_by=str(f.attrs.get("made_by", "")),
            )
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise DatasetError(f"{path}: corrupt dataset: {type(exc).__name__}: {exc}") from None
    if ds.states.dtype.kind != "f" or ds.labels.dtype.kind not in "iu":
        raise DatasetError(f"{path}: /states must be float and /labels integer "
                           f"(got {ds.states.dtype} and {ds.labels.dtype})")
    _validate(ds, str(path))
    return ds
