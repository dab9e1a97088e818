"""Shared helpers of the Hydra entry points."""

from __future__ import annotations

import functools
import importlib
import logging
import os
import re
import sys
import traceback
from pathlib import Path

from omegaconf import OmegaConf

from auvjax.errors import AuvjaxError
from auvjax.provenance import allocator

log = logging.getLogger("auvjax")
# JAX logs its backend probing (TPU, CUDA) at INFO; under Hydra that reads as an error
logging.getLogger("jax._src.xla_bridge").setLevel(logging.WARNING)
logging.getLogger("absl").setLevel(logging.WARNING)  # orbax logs every save at INFO


def _hydra_subdir(enabled: bool, process_id: int | str | None) -> str | None:
    """``hydra.output_subdir`` (``conf/hydra/default.yaml``): ``.hydra``, except in the
    processes after the first of a job (``distributed.*``), which share process 0's folder
    and leave its record of the job (its overrides among it) to process 0 alone."""
    if enabled and process_id is None:  # the cluster's environment names it (JAX reads the same)
        process_id = os.environ.get("SLURM_PROCID") or os.environ.get("OMPI_COMM_WORLD_RANK")
    return None if enabled and process_id is not None and int(process_id) != 0 else ".hydra"


def _help_header(app_name: str) -> str:
    """``--help``'s header (``conf/hydra/default.yaml``): the entry point's module docstring,
    which says what ``python -m auvjax.<app_name>`` does and writes, without its markup."""
    name = f"auvjax.{app_name}"
    main = sys.modules.get("__main__")
    if getattr(getattr(main, "__spec__", None), "name", None) == name:  # python -m: do not import it twice
        doc = main.__doc__ or ""
    else:
        try:
            doc = importlib.import_module(name).__doc__ or ""
        except ImportError:
            doc = ""
    doc = re.sub(r":\w+:`~?([^`]+)`", r"\1", doc.replace("``", ""))  # :func:`name` -> name
    return doc.strip() or name


OmegaConf.register_new_resolver("auvjax.hydra_subdir", _hydra_subdir, replace=True)
OmegaConf.register_new_resolver("auvjax.help_header", _help_header, replace=True)


def clean_errors(fn):
    """Report an :class:`AuvjaxError`, or a full disk, as one readable line and exit 2, no
    traceback.

    In a job of several processes (:mod:`auvjax.distributed`) every failure also ends the
    process at once (:func:`~auvjax.distributed.leave_job`), so that the others stop at once
    instead of waiting for it; one that another process's stop caused is one line too."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except AuvjaxError as exc:
            print(f"auvjax: error: {exc}", file=sys.stderr)
            _leave_if_alone(exc, 2)
            raise SystemExit(2) from None
        except Exception as exc:
            from auvjax.files import disk_full_message

            full = disk_full_message(exc)  # where no auvjax writer saw it (orbax, matplotlib)
            if full is not None:
                print(f"auvjax: error: {full}", file=sys.stderr)
                _leave_if_alone(exc, 2)
                raise SystemExit(2) from None
            if not _in_job():
                raise
            from auvjax.distributed import peer_failure, report_stopped_peer

            if peer_failure(exc):
                report_stopped_peer(_first_line(exc))
                _leave_if_alone(exc, 2)
            traceback.print_exc()
            _leave_if_alone(exc, 1)
            raise

    return wrapper


def _in_job() -> bool:
    """Whether this process is one of several in a JAX job (without importing JAX for it)."""
    if "jax" not in sys.modules:
        return False
    from auvjax.distributed import multiprocess

    return multiprocess()


def _leave_if_alone(exc: BaseException, code: int) -> None:
    """End a process of a job at once, unless all its processes stop on ``exc`` together."""
    if _in_job():
        from auvjax.distributed import known_to_all, leave_job

        if not known_to_all(exc):
            first = _first_line(exc)  # posted for the other processes
            leave_job(code, why=first if isinstance(exc, AuvjaxError) else f"{type(exc).__name__}: {first}")


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [""])[0]


def allocator_hint(recomputed_gates: bool = False) -> str | None:
    """One line on how to train faster on CPU, or None. With glibc's malloc: tcmalloc (the gates'
    per-step buffers are mapped afresh and fault in at every step under glibc; tcmalloc trains
    them 1.2-2.9x faster, README, "Memory allocator"). With tcmalloc or jemalloc loaded and
    ``recomputed_gates`` (a Light LSTM that recomputes its gates in the backward pass, its
    default): storing them, faster there. None where neither applies (or not on Linux)."""
    malloc = allocator()
    if malloc in ("tcmalloc", "jemalloc"):
        return (f"training on CPU with {malloc}: the Light LSTM trains faster storing its LSTM gates for the "
                f"backward pass than recomputing them (its default; 1.15x on the D100 runs' step): "
                f"+model.light_lstm.remat=false (README, 'Recomputed gates')") if recomputed_gates else None
    if malloc != "glibc":
        return None
    found = sorted(Path("/usr/lib").glob("*/libtcmalloc_minimal.so.4"))
    how = (f"LD_PRELOAD={found[0]} python -m ..." if found
           else "install libtcmalloc-minimal4 (Debian, Ubuntu), then LD_PRELOAD=.../libtcmalloc_minimal.so.4 ...")
    return (f"training on CPU with glibc's malloc; with tcmalloc the gates trained 1.2-2.9x faster in the "
            f"README's measurements ('Memory allocator'): {how}")


def output_dir() -> Path:
    """The Hydra run's output directory (``${hydra:runtime.output_dir}``)."""
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def check_writable(folder: Path, what: str = "output folder") -> None:
    """Fail early, before hours of work, if results could not be written to ``folder``."""
    import tempfile

    from auvjax.errors import ConfigError

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ConfigError(f"{what} {folder} is not writable: {exc}") from None


def existing_ancestor(path: Path) -> Path:
    """``path`` itself if it exists, else its nearest existing parent."""
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _overrides(argv: list[str]) -> dict[str, str]:
    """The command line's ``key=value`` overrides, ``+``/``++`` prefixes taken off the keys."""
    return {key.lstrip("+"): value for key, sep, value in (a.partition("=") for a in argv) if sep}


def precheck_output_dirs(argv: list[str]) -> None:
    """Hydra creates ``hydra.run.dir`` / ``hydra.sweep.dir`` before the job starts and fails
    with a traceback when it cannot: check those overrides first and exit with one line."""
    overrides = _overrides(argv)
    for value in (overrides.get("hydra.run.dir"), overrides.get("hydra.sweep.dir")):
        if not value:
            continue
        probe = existing_ancestor(Path(value).expanduser().absolute())
        problem = (f"{probe} is not a directory" if not probe.is_dir() else
                   f"{probe} is not writable" if not os.access(probe, os.W_OK | os.X_OK) else None)
        if problem:
            print(f"auvjax: error: cannot create the output folder {value}: {problem}", file=sys.stderr)
            raise SystemExit(2)


def _importable(main):
    """``main`` as its module's own attribute where it runs as ``python -m auvjax.X``, so that a
    launcher that pickles the task function into worker processes (Hydra's joblib and submitit)
    sends it by reference and the workers import the module, instead of a copy by value of the
    function from ``__main__`` whose module globals must each pickle."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if getattr(main, "__module__", None) != "__main__" or spec is None:
        return main
    # (the entry points name conf/ by its absolute path: imported, not run, a module's relative
    # config_path would be looked up as a Python package)
    return getattr(importlib.import_module(spec.name), main.__name__)


class KeptRecord:
    """The Hydra record (``.hydra/``) of the folder a single run names with ``hydra.run.dir=``,
    kept from before the run: Hydra rewrites it before the job starts, so a rerun there that is
    refused (a bad value: exit 2) would leave the finished job's results beside the record of a
    job that never ran. :meth:`restore` puts the record back where the refused run left every
    other file in the folder as it found it (the job's log aside)."""

    def __init__(self, argv: list[str]):
        self.files: dict[Path, bytes] = {}
        self.outputs: dict[str, tuple[int, int]] = {}
        self.folder: Path | None = None
        overrides = _overrides(argv)
        if any(a in ("-m", "--multirun") for a in argv) or overrides.get("distributed.enabled", "").lower() == "true":
            return  # a sweep's folders are its jobs'; a job of several processes shares one folder
        if overrides.get("hydra.run.dir"):
            self.folder = Path(overrides["hydra.run.dir"]).expanduser()
            record = self.folder / ".hydra"
            if record.is_dir():
                self.files = {p: p.read_bytes() for p in record.iterdir() if p.is_file()}
                self.outputs = self._outputs()

    def _outputs(self) -> dict[str, tuple[int, int]]:
        """(size, mtime) of every file in the folder but the record and the logs."""
        out = {}
        for p in self.folder.rglob("*"):
            rel = p.relative_to(self.folder)
            if ".hydra" not in rel.parts and p.suffix != ".log" and p.is_file():
                st = p.stat()
                out[str(rel)] = (st.st_size, st.st_mtime_ns)
        return out

    def restore(self) -> None:
        if not self.files or self._outputs() != self.outputs:
            return
        for path, data in self.files.items():
            if not path.exists() or path.read_bytes() != data:
                path.write_bytes(data)
        log.info("kept the Hydra record already in %s (.hydra/): the refused run changed nothing else there",
                 self.folder)


def entry(main) -> None:
    """Run a Hydra ``main`` after :func:`precheck_output_dirs`, with JAX's persistent
    compilation cache on (:func:`auvjax.enable_compilation_cache`), and end quietly when
    stdout's reader closes the pipe early. A single run refused in a folder that holds a
    record leaves that record as it was (:class:`KeptRecord`)."""
    from auvjax import enable_compilation_cache

    precheck_output_dirs(sys.argv[1:])
    enable_compilation_cache(export=True)  # a sweep's worker processes inherit it
    kept = KeptRecord(sys.argv[1:])
    try:
        _importable(main)()
        sys.stdout.flush()
    except SystemExit as exc:
        if exc.code == 2:
            kept.restore()
        raise
    except BrokenPipeError:
        # stdout's reader left (``--help | head``): end quietly, as a Unix tool does on SIGPIPE.
        # stdout goes to /dev/null so that the interpreter's own flush at exit cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(141) from None  # 128 + SIGPIPE, the shell's status for a tool it killed
