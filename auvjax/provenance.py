"""What produced a result: the machine, the library versions and the code, recorded beside it.

A job is deterministic for a fixed seed on one kind of machine, not across kinds. XLA:CPU
compiles for the host's instruction set (vector width, fused multiply-add) and splits large
products over the cores it may use, so the same code, seed and data can train another network
on a CPU with other extensions or another number of usable cores: one epoch of the D10 Light LSTM
(stride-10 windows, seed 0) ends at a training loss of 1.75183 with AVX2 + FMA and 1.77654 with
``XLA_FLAGS=--xla_cpu_max_isa=AVX`` on the same CPU; the big LSTM's first epoch at 2.276639 on
one core and 2.276522 on two (session 45, README "Reliability"). ``results.json``
(``auvjax.run``), ``report.json`` (``auvjax.identify``), ``monitor.json``, ``log_replay.json`` and
the benchmarks' JSON therefore carry :func:`machine_info` and :func:`code_version`, each dataset
file and training history its own record, and a job or checkpoint resumed on another kind of
machine says so (:func:`machine_differences`).
"""

from __future__ import annotations

import copy
import functools
import importlib.metadata
import os
import platform
import subprocess
from collections import Counter
from pathlib import Path
from typing import Any

# Extensions that change the code XLA:CPU and its kernels run: x86, then Arm (/proc/cpuinfo names).
ISA_EXTENSIONS = ("sse4_2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512bw", "avx512vl", "avx512_vnni",
                  "avx512_bf16", "avx512_fp16", "avx_vnni", "amx_tile", "amx_bf16", "amx_int8",
                  "asimd", "asimdhp", "asimddp", "sve", "sve2", "bf16", "i8mm")
PACKAGES = ("jax", "jaxlib", "flax", "optax", "diffrax", "numpy", "scikit-learn", "h5py")
# What must agree for a rerun to repeat a result bit for bit (the OS and Python are recorded, not compared).
SAME_KIND_KEYS = ("cpu", "isa", "cores", "backend", "devices", "xla_flags", "versions")


def parse_cpuinfo(text: str) -> tuple[str, list[str]]:
    """The CPU model and its :data:`ISA_EXTENSIONS` (in that order) from ``/proc/cpuinfo`` text;
    ``""`` and ``[]`` where the text does not say."""
    model, flags = "", None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if not model and key in ("model name", "cpu model"):
            model = value.strip()
        elif flags is None and key in ("flags", "features"):
            flags = set(value.split())
    return model, [f for f in ISA_EXTENSIONS if f in (flags or ())]


def parse_cpu_id(text: str) -> str:
    """The first processor's identity below its model name, from ``/proc/cpuinfo`` text: on x86
    ``"AuthenticAMD family 23 model 1 stepping 2"``, on Arm ``"implementer 0x41 part 0xd0c"``;
    ``""`` where the text does not say. A virtual machine may give one model name ("AMD EPYC") to
    CPUs of several generations, which train at different speeds."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if key == "processor" and fields:
            break  # the first processor's block only
        fields[key] = value.strip()
    x86 = "cpu family" in fields
    named = (("family", "cpu family"), ("model", "model"), ("stepping", "stepping")) if x86 else \
        (("implementer", "cpu implementer"), ("part", "cpu part"))
    words = [fields.get("vendor_id", "") if x86 else "", *(f"{n} {fields[k]}" for n, k in named if fields.get(k))]
    return " ".join(w for w in words if w)


def last_level_cache(root: Path = Path("/sys/devices/system/cpu/cpu0/cache")) -> str | None:
    """The size of the first core's last-level cache as sysfs writes it (``"L3 8192K"``), None
    where sysfs does not say (not Linux)."""
    levels = []
    for index in root.glob("index*"):
        try:
            levels.append((int((index / "level").read_text()), (index / "size").read_text().strip()))
        except (OSError, ValueError):
            continue
    if not levels:
        return None
    level, size = max(levels)
    return f"L{level} {size}"


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask, e.g. under ``taskset`` or a batch
    scheduler), which XLA:CPU's thread pool follows; ``os.cpu_count()`` where there is no mask."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


@functools.cache
def allocator() -> str | None:
    """The malloc this process runs on: ``"tcmalloc"`` or ``"jemalloc"`` when one is loaded
    (``LD_PRELOAD``), else ``"glibc"``; None where the process maps cannot be read (not Linux).
    It moves CPU training speed (README, "Memory allocator")."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    return next((name for name in ("tcmalloc", "jemalloc") if name in maps), "glibc")


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_info() -> dict[str, Any]:
    """The CPU (model, ISA extensions, family and model numbers, last-level cache), its core count
    and the cores this process may use, OS, JAX backend, local devices, ``XLA_FLAGS``, the malloc
    (:func:`allocator`) and the versions of :data:`PACKAGES`, as a JSON-ready dict (a fresh copy:
    callers may change it). Initialises JAX's backend."""
    return copy.deepcopy(_machine_info())


@functools.cache
def _machine_info() -> dict[str, Any]:
    import jax

    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:  # not Linux
        text = ""
    model, isa = parse_cpuinfo(text)
    kinds = Counter(d.device_kind for d in jax.local_devices())
    return {"cpu": model or platform.processor() or platform.machine(), "isa": isa,
            # recorded, not compared: they move speed; results repeat across them (README, "Reliability")
            "cpu_id": parse_cpu_id(text), "cache": last_level_cache(), "cpu_count": os.cpu_count(),
            "cores": usable_cores(),
            "platform": platform.platform(), "python": platform.python_version(),
            "backend": jax.default_backend(), "devices": [f"{n} x {k}" for k, n in sorted(kinds.items())],
            # flags that change the compiled programs: host device count, optimisation level, ISA cap
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "malloc": allocator(),  # moves CPU training speed, not results
            "versions": {p: _version(p) for p in PACKAGES}}


def code_version() -> dict[str, Any]:
    """auvjax's version and, when it runs from a git checkout, the commit and whether the checkout
    has uncommitted changes (``commit`` None otherwise, e.g. an installed wheel); a fresh copy."""
    return dict(_code_version())


@functools.cache
def _code_version() -> dict[str, Any]:
    import auvjax

    here = Path(auvjax.__file__).resolve().parent
    info: dict[str, Any] = {"version": auvjax.__version__, "commit": None, "dirty": None}
    try:
        git = functools.partial(subprocess.run, cwd=here, capture_output=True, text=True, timeout=10)
        head = git(["git", "rev-parse", "HEAD"])
        if head.returncode == 0:
            status = git(["git", "status", "--porcelain", "--untracked-files=no", "--", "."])
            dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
            info.update(commit=head.stdout.strip(), dirty=dirty)
    except (OSError, subprocess.SubprocessError):  # no git here
        pass
    return info


def made_by() -> dict[str, Any]:
    """What makes a result now: ``{"machine": machine_info(), "code": code_version()}``."""
    return {"machine": machine_info(), "code": code_version()}


def describe(record: dict[str, Any] | None = None) -> str:
    """A :func:`made_by` record (default: this process's) as one log line: ``AMD EPYC [sse4_2 avx
    avx2 fma f16c] (AuthenticAMD family 23 model 1 stepping 2, L3 8192K), 2 usable cores, 1 x cpu;
    auvjax 0.1.0 at 0123456789ab``."""
    record = made_by() if record is None else record
    m, code = record["machine"], record["code"]
    at = (f" at {code['commit'][:12]}{' with uncommitted changes' if code['dirty'] else ''}"
          if code.get("commit") else "")
    below = ", ".join(x for x in (m.get("cpu_id"), m.get("cache")) if x)  # (records before session 47: neither)
    return (f"{machine_label(m)}{f' ({below})' if below else ''}, {m['cores']} usable cores, "
            f"{', '.join(m['devices'])}; auvjax {code['version']}{at}")


def machine_differences(before: dict[str, Any] | None, now: dict[str, Any] | None = None) -> list[str]:
    """What differs between two :func:`machine_info` records in :data:`SAME_KIND_KEYS`, as
    ``"key: before -> now"`` lines (``now``: this machine); empty when they agree or when
    ``before`` was not recorded (a result older than the record)."""
    if not isinstance(before, dict):
        return []
    now = machine_info() if now is None else now
    return [f"{k}: {before.get(k)} -> {now.get(k)}" for k in SAME_KIND_KEYS if before.get(k) != now.get(k)]


def machine_label(info: dict[str, Any] | None) -> str | None:
    """One line for tables: ``"AMD EPYC [sse4_2 avx avx2 fma f16c]"`` (None: not recorded)."""
    if not isinstance(info, dict):
        return None
    return f"{info.get('cpu', '?')} [{' '.join(info.get('isa') or [])}]"
