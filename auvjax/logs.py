"""Real-log loader: vehicle logs (CSV or HDF5) split into runs, validated.

A log has one row per sample with at least the velocity columns (``u v r``, m/s and
rad/s) and the thruster command columns (``th1 th2 th3`` by default; ``command_columns``). Optional columns: ``run``
(an integer run id; rows of one run are consecutive), accelerations (``udot vdot rdot``)
and a time column ``t`` in seconds (otherwise ``sample_period_s`` sets it, 0.25 s by
default, as for the Dagon logs). Runs are kept apart: nothing is ever integrated or
differenced across a run boundary.

HDF5 logs hold one 1-D dataset per column, at the root or under ``/log``. Other columns
(a timestamp string, a mode label, another sensor) are neither read nor checked. A log whose
columns are named otherwise is read through ``columns``, the log's name of each column by
auvjax's (``{"u": "surge", "t": "time_s", "th1": "port"}``); the names it leaves out are read
as they are.

Every problem (missing column, NaN or inf, non-numeric cell, a run too short, time
going backwards or stepping more than half a sample period off the log's period, an empty
file) raises :class:`~auvjax.errors.LogError` naming the file, the column and the row
(1-based data rows, the header not counted).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from auvjax.errors import ConfigError, LogError

VELOCITIES = ("u", "v", "r")
# |u|, |v| (m/s) and |r| (rad/s) that no hovering vehicle's log reaches in SI units: above
# them a log is most likely in another unit (cm/s, deg/s)
PLAUSIBLE_SPEED = {"u": 10.0, "v": 10.0, "r": 2 * np.pi}
ACCELERATIONS = ("udot", "vdot", "rdot")
COMMANDS = ("th1", "th2", "th3")


@dataclass(frozen=True)
class Run:
    """One contiguous run of a log.

    Attributes:
        run_id: the run's id.
        t: (T,) sample times, s.
        nu: (T, 3) body velocities (u, v, r).
        cmd: (T, n) thruster commands.
        nu_dot: (T, 3) logged accelerations, or None.
    """

    run_id: int
    t: np.ndarray
    nu: np.ndarray
    cmd: np.ndarray
    nu_dot: np.ndarray | None

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def accelerations(self) -> np.ndarray:
        """(T, 3) the logged accelerations, or central differences of the velocities where the
        run logs none (one-sided at its ends), m/s² and rad/s²."""
        return self.nu_dot if self.nu_dot is not None else np.gradient(self.nu, self.t, axis=0)

    def columns(self, command_columns: Sequence[str]) -> dict[str, np.ndarray]:
        """The run's (T,) signals by name: ``u v r``, ``udot vdot rdot`` (:attr:`accelerations`)
        and the commands, named ``command_columns``."""
        cols = dict(zip(VELOCITIES, self.nu.T)) | dict(zip(ACCELERATIONS, self.accelerations.T))
        return cols | dict(zip(command_columns, self.cmd.T))

    def __len__(self) -> int:
        return self.t.shape[0]


@dataclass(frozen=True)
class Log:
    """A validated log: its runs and where it came from."""

    runs: tuple[Run, ...]
    source: str
    sample_period_s: float
    command_columns: tuple[str, ...]

    def select(self, run_ids: Sequence[int] | None) -> Log:
        """The log restricted to some run ids (all runs for None)."""
        if run_ids is None:
            return self
        have = {r.run_id for r in self.runs}
        missing = sorted(set(run_ids) - have)
        if missing:
            raise LogError(f"{self.source}: runs {missing} not in the log (runs: {sorted(have)})")
        return Log(tuple(r for r in self.runs if r.run_id in set(run_ids)), self.source,
                   self.sample_period_s, self.command_columns)

    @property
    def run_ids(self) -> list[int]:
        return [r.run_id for r in self.runs]

    def resampled(self, period_s: float) -> Log:
        """The log at another sample period: each run's signals linearly interpolated at
        ``t0, t0 + period_s, ...`` up to its last sample; a run without accelerations gets central
        differences of its velocities at its own rate first (:attr:`Run.accelerations`). A run
        shorter than two new samples is a LogError."""
        if not period_s > 0:
            raise LogError(f"the resampling period must be positive, got {period_s}")
        runs = []
        for r in self.runs:
            t = r.t[0] + np.arange(int(np.floor((r.t[-1] - r.t[0]) / period_s + 1e-9)) + 1) * period_s
            if len(t) < 2:
                raise LogError(f"{self.source}: run {r.run_id} ({r.duration_s:.3g} s) is shorter than two samples "
                               f"at {period_s:.3g} s")
            at = lambda x: np.stack([np.interp(t, r.t, col) for col in x.T], -1)  # noqa: E731
            runs.append(Run(r.run_id, t, at(r.nu), at(r.cmd), at(r.accelerations)))
        return Log(tuple(runs), self.source, float(period_s), self.command_columns)

    def columns(self, run: Run) -> dict[str, np.ndarray]:
        """One of its runs' signals by name (:meth:`Run.columns`, commands by this log's names)."""
        return run.columns(self.command_columns)

    def concat(self, field: str) -> np.ndarray:
        """One field of all runs, concatenated along time (for statistics only)."""
        return np.concatenate([getattr(r, field) for r in self.runs], axis=0)


def _read_csv(path: Path, wanted: set[str], required: Sequence[str]) -> tuple[dict[str, np.ndarray], list[str]]:
    """The ``wanted`` columns the file has, as floats, and every column name in its header
    (other columns may hold anything, e.g. a timestamp string or a mode label). A header
    without the ``required`` columns returns no columns: its rows are not worth a message."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise LogError(f"{path}: empty file (no header row)") from None
            rows = [row for row in reader if row and any(cell.strip() for cell in row)]
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not UTF-8 text: {exc}") from None
    if len(set(header)) != len(header):
        raise LogError(f"{path}: duplicate column names in header {header}")
    if any(c not in header for c in required):
        return {}, header
    if not rows:
        raise LogError(f"{path}: no data rows")
    used = [j for j, name in enumerate(header) if name in wanted]
    data = np.empty((len(rows), len(used)))
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise LogError(f"{path}: row {i + 1} has {len(row)} fields, the header has {len(header)}")
        for k, j in enumerate(used):
            try:
                data[i, k] = float(row[j])
            except ValueError:
                raise LogError(f"{path}: column {header[j]!r}, row {i + 1}: not a number: {row[j]!r}") from None
    return {header[j]: data[:, k] for k, j in enumerate(used)}, header


def _read_hdf5(path: Path, wanted: set[str]) -> tuple[dict[str, np.ndarray], list[str]]:
    """The ``wanted`` 1-D datasets of the file (or of its ``log`` group), and every dataset name."""
    try:
        with h5py.File(path, "r") as f:
            group = f["log"] if "log" in f else f
            names = [name for name, item in group.items() if isinstance(item, h5py.Dataset)]
            out = {}
            for name in names:
                if name not in wanted:
                    continue
                item = group[name]
                if item.ndim != 1:
                    raise LogError(f"{path}: column {name!r} must be 1-D, has shape {item.shape}")
                if item.dtype.kind not in "fiub":
                    raise LogError(f"{path}: column {name!r} is not numeric (dtype {item.dtype})")
                out[name] = np.asarray(item[()], dtype=float)
    except LogError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise LogError(f"{path}: not a readable HDF5 log: {exc}") from None
    if not names:
        raise LogError(f"{path}: no columns found")
    lengths = {k: v.shape[0] for k, v in out.items()}
    if len(set(lengths.values())) > 1:
        raise LogError(f"{path}: columns have different lengths: {lengths}")
    if lengths and next(iter(lengths.values())) == 0:
        raise LogError(f"{path}: no data rows")
    return out, names


def load_log(
    path: str | Path,
    *,
    sample_period_s: float = 0.25,
    velocity_columns: Sequence[str] = VELOCITIES,
    command_columns: Sequence[str] = COMMANDS,
    accel_columns: Sequence[str] | None = ACCELERATIONS,
    run_column: str = "run",
    time_column: str = "t",
    min_run_samples: int = 2,
    columns: Mapping[str, str] | None = None,
) -> Log:
    """Load and validate a CSV or HDF5 log (see the module docstring).

    Args:
        sample_period_s: used when the log has no time column, s.
        accel_columns: logged accelerations; None or absent columns: no accelerations.
        min_run_samples: shortest acceptable run (e.g. one fitting window).
        columns: the log's own column names, by the names above (velocity, command,
            acceleration, run and time columns); a name it leaves out is the log's too. The
            returned log's ``command_columns`` are the names above, not the log's.
    """
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such log file")
    if not sample_period_s > 0:
        raise LogError(f"sample_period_s must be positive, got {sample_period_s}")
    names = tuple(command_columns)
    src = column_map(columns, [*velocity_columns, *names, *(accel_columns or ()), run_column, time_column])
    velocity_columns, command_columns = [src[c] for c in velocity_columns], [src[c] for c in names]
    accel_columns = None if accel_columns is None else [src[c] for c in accel_columns]
    run_column, time_column = src[run_column], src[time_column]
    needed = list(velocity_columns) + list(command_columns)
    wanted = {*needed, *(accel_columns or ()), run_column, time_column}  # other columns are not read
    if path.suffix.lower() in (".h5", ".hdf5", ".hdf"):
        cols, present = _read_hdf5(path, wanted)
    else:
        if path.stat().st_size == 0:
            raise LogError(f"{path}: empty file")
        cols, present = _read_csv(path, wanted, needed)
    missing = [c for c in needed if c not in present]
    if missing:
        renamed = {src_name: name for name, src_name in src.items() if src_name != name}
        read_for = f" (read for {[renamed.get(c, c) for c in missing]})" if any(c in renamed for c in missing) else ""
        raise LogError(f"{path}: missing required column(s) {missing}{read_for}; columns present: {sorted(present)}")
    use_acc = accel_columns is not None and all(c in cols for c in accel_columns)
    checked = needed + (list(accel_columns) if use_acc else [])
    checked += [c for c in (run_column, time_column) if c in cols]
    for c in checked:
        bad = ~np.isfinite(cols[c])
        if bad.any():
            row = int(np.argmax(bad)) + 1
            raise LogError(f"{path}: column {c!r}, row {row}: value {cols[c][row - 1]} is NaN or inf")
    n = cols[needed[0]].shape[0]
    run_ids = cols[run_column] if run_column in cols else np.zeros(n)
    if np.any(run_ids != np.round(run_ids)):
        row = int(np.argmax(run_ids != np.round(run_ids))) + 1
        raise LogError(f"{path}: column {run_column!r}, row {row}: run ids must be integers")
    # a run is a maximal block of consecutive rows with the same id
    starts = np.flatnonzero(np.r_[True, run_ids[1:] != run_ids[:-1]])
    ends = np.r_[starts[1:], n]
    seen: set[int] = set()
    runs = []
    for s, e in zip(starts, ends):
        rid = int(run_ids[s])
        if rid in seen:
            raise LogError(f"{path}: column {run_column!r}, row {s + 1}: run {rid} appears in two "
                           f"separate blocks; rows of one run must be consecutive")
        seen.add(rid)
        if e - s < min_run_samples:
            raise LogError(f"{path}: run {rid} (rows {s + 1}-{e}) has {e - s} samples, fewer than "
                           f"the {min_run_samples} needed")
        if time_column in cols:
            t = cols[time_column][s:e]
            back = np.flatnonzero(np.diff(t) <= 0)
            if back.size:
                row = s + int(back[0]) + 2
                raise LogError(f"{path}: column {time_column!r}, row {row}: time is not increasing "
                               f"({t[back[0]]} then {t[back[0] + 1]})")
        else:
            t = np.arange(e - s) * sample_period_s
        runs.append(Run(
            run_id=rid,
            t=np.asarray(t, float),
            nu=np.stack([cols[c][s:e] for c in velocity_columns], -1),
            cmd=np.stack([cols[c][s:e] for c in command_columns], -1),
            nu_dot=np.stack([cols[c][s:e] for c in accel_columns], -1) if use_acc else None,
        ))
    period = float(np.median(np.concatenate([np.diff(r.t) for r in runs]))) if time_column in cols \
        else sample_period_s
    if time_column in cols:  # the models step at one sample period: a gap would join two stretches
        for s, r in zip(starts, runs):
            off = np.flatnonzero(np.abs(np.diff(r.t) - period) > 0.5 * period)
            if off.size:
                k = int(off[0])
                raise LogError(f"{path}: column {time_column!r}, row {s + k + 2}: a time step of "
                               f"{r.t[k + 1] - r.t[k]:.6g} s in run {r.run_id}, where the log's sample period is "
                               f"{period:.6g} s (dropped samples, or another rate); give the part after it a run "
                               f"id of its own, or resample the log to one period")
    return Log(tuple(runs), str(path), period, names)


def column_map(columns: Mapping[str, str] | None, reads: Sequence[str]) -> dict[str, str]:
    """The log's column of each name in ``reads`` (:func:`load_log`'s ``columns``, completed
    by the names themselves); a ConfigError for a name it does not read, a column name that is
    not a non-empty string, or two names that would read one column."""
    columns = dict(columns or {})
    unknown = [k for k in columns if k not in reads]
    if unknown:
        raise ConfigError(f"column map {columns}: {unknown} not among the columns a log is read for: {list(reads)}")
    bad = {k: v for k, v in columns.items() if not (isinstance(v, str) and v.strip())}
    if bad:
        raise ConfigError(f"column map {columns}: the log's column names must be non-empty strings, got {bad}")
    src = {name: columns.get(name, name).strip() for name in reads}
    by_column: dict[str, list[str]] = {}
    for name, col in src.items():
        by_column.setdefault(col, []).append(name)
    shared = {col: names for col, names in by_column.items() if len(names) > 1}
    if shared:
        col, names = next(iter(shared.items()))
        raise ConfigError(f"column map {columns}: {names} would all read the log's column {col!r}")
    return src


def unit_warnings(log: Log, command_limit: Sequence[float] | None = None, margin: float = 1.1) -> list[str]:
    """Readable lines for what in ``log`` looks like another unit than the model's: a velocity
    above :data:`PLAUSIBLE_SPEED` (cm/s, deg/s), or a command beyond ``margin`` times its
    thruster's ``command_limit`` (a PWM pulse width for a thruster of commands up to 13, say).
    The log is still read as it is; nothing is converted."""
    out = []
    nu, cmd = np.abs(log.concat("nu")), np.abs(log.concat("cmd"))
    runs = np.concatenate([np.full(len(r), r.run_id) for r in log.runs])
    for j, (name, bound) in enumerate(PLAUSIBLE_SPEED.items()):
        k = int(np.argmax(nu[:, j]))
        if nu[k, j] > bound:
            unit = "rad/s; in deg/s?" if name == "r" else "m/s; in cm/s?"
            out.append(f"{log.source}: {name} reaches {nu[k, j]:.4g} (run {runs[k]}), more than any hovering vehicle "
                       f"moves ({bound:.3g} {unit}): auvjax reads velocities in SI units")
    if command_limit is not None:
        limit = np.broadcast_to(np.asarray(command_limit, float), (cmd.shape[1],))
        for j, name in enumerate(log.command_columns):
            k = int(np.argmax(cmd[:, j]))
            if cmd[k, j] > margin * limit[j]:
                out.append(f"{log.source}: command {name} reaches {cmd[k, j]:.4g} (run {runs[k]}), "
                           f"{cmd[k, j] / limit[j]:.3g} times its thruster's command_limit {limit[j]:.4g}: are the "
                           "log's commands in the vehicle's command units?")
    return out
