"""The machine record beside every result (auvjax.provenance)."""

import json
import os
import subprocess
from pathlib import Path

import jax

import auvjax
from auvjax.config import DataConfig
from auvjax.dataset import read_dataset, write_dataset
from auvjax.generate import build_dataset
from auvjax.provenance import (
    ISA_EXTENSIONS,
    allocator,
    code_version,
    describe,
    last_level_cache,
    machine_differences,
    machine_info,
    machine_label,
    made_by,
    parse_cpu_id,
    parse_cpuinfo,
)
from auvjax.vehicle import load_vehicle

from .conftest import ROOT

X86 = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 17
model name\t: AMD EPYC 9B14
stepping\t: 1
flags\t\t: fpu vme sse sse2 ssse3 fma sse4_1 sse4_2 avx f16c avx2 avx512f avx512bw avx512vl
processor\t: 1
vendor_id\t: GenuineIntel
cpu family\t: 6
model name\t: AMD EPYC 9B14
flags\t\t: fpu sse2
"""
ARM = """processor\t: 0
BogoMIPS\t: 243.75
Features\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid asimddp sve
CPU implementer\t: 0x41
CPU architecture: 8
CPU part\t: 0xd0c
"""


def test_cpu_model_and_isa_extensions_are_read_from_cpuinfo():
    assert parse_cpuinfo(X86) == ("AMD EPYC 9B14", ["sse4_2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512bw",
                                                    "avx512vl"])  # the first processor's, in ISA_EXTENSIONS order
    assert parse_cpuinfo(ARM) == ("", ["asimd", "asimdhp", "asimddp", "sve"])
    assert parse_cpuinfo("") == ("", [])


def test_cpus_that_share_a_model_name_are_told_apart_by_family_model_and_cache(tmp_path):
    """A VM may call CPUs of two generations "AMD EPYC" (session 47's host trains at half the speed of
    session 46's, with the same ISA flags): the record keeps the numbers below the name."""
    assert parse_cpu_id(X86) == "AuthenticAMD family 25 model 17 stepping 1"  # the first processor's
    assert parse_cpu_id(ARM) == "implementer 0x41 part 0xd0c"
    assert parse_cpu_id("") == ""
    for index, level, size in (("index0", "1", "32K"), ("index2", "2", "1024K"), ("index3", "3", "8192K")):
        (tmp_path / index).mkdir()
        (tmp_path / index / "level").write_text(level + "\n")
        (tmp_path / index / "size").write_text(size + "\n")
    assert last_level_cache(tmp_path) == "L3 8192K" and last_level_cache(tmp_path / "absent") is None
    here = machine_info()
    assert isinstance(here["cpu_id"], str) and (here["cache"] is None or here["cache"].startswith("L"))
    # recorded, not compared: both first epochs of session 45's check repeat on both hosts (README)
    assert machine_differences(dict(here, cpu_id="AuthenticAMD family 25 model 1 stepping 1", cache="L3 32768K")) == []


def test_this_machine_is_recorded_with_its_backend_and_library_versions():
    info = machine_info()
    assert isinstance(info["cpu"], str) and info["cpu"]
    assert set(info["isa"]) <= set(ISA_EXTENSIONS)
    assert info["backend"] == jax.default_backend()
    assert sum(int(d.split(" x ")[0]) for d in info["devices"]) == jax.local_device_count()
    assert info["versions"]["jax"] == jax.__version__ and info["versions"]["flax"]
    assert 1 <= info["cores"] <= info["cpu_count"]
    assert info["xla_flags"] == os.environ.get("XLA_FLAGS", "")  # the suite's: level 0 (tests/conftest.py)
    assert info["malloc"] == allocator() and info["malloc"] in ("glibc", "tcmalloc", "jemalloc", None)
    info["cpu"] = "changed by a caller"  # each call returns its own copy
    assert machine_info()["cpu"] != "changed by a caller"


def test_what_a_rerun_needs_to_repeat_a_result_is_compared():
    here = machine_info()
    assert machine_differences(here) == [] and machine_differences(None) == []  # no record: an older result
    other = dict(here, isa=["sse4_2"], cpu_count=64, platform="elsewhere")  # the machine's core count and OS may differ
    assert machine_differences(other) == [f"isa: ['sse4_2'] -> {here['isa']}"]
    more = here["cores"] + 1  # XLA splits large products over the usable cores
    assert machine_differences(dict(here, cores=more)) == [f"cores: {more} -> {here['cores']}"]
    newer = dict(here, versions=dict(here["versions"], jax="0.0.1"))
    assert machine_differences(newer) == [f"versions: {newer['versions']} -> {here['versions']}"]


def test_what_made_a_result_reads_as_one_log_line():
    machine = dict(machine_info(), cpu="AMD EPYC", isa=["avx2", "fma"], cores=2, devices=["1 x cpu"],
                   cpu_id="AuthenticAMD family 23 model 1 stepping 2", cache="L3 8192K")
    code = {"version": "0.1.0", "commit": "0123456789abcdef", "dirty": True}
    assert describe({"machine": machine, "code": code}) == \
        ("AMD EPYC [avx2 fma] (AuthenticAMD family 23 model 1 stepping 2, L3 8192K), 2 usable cores, 1 x cpu; "
         "auvjax 0.1.0 at 0123456789ab with uncommitted changes")
    older = {k: v for k, v in machine.items() if k not in ("cpu_id", "cache")}  # a record before session 47
    assert describe({"machine": older, "code": code}).startswith("AMD EPYC [avx2 fma], 2 usable cores, 1 x cpu; ")
    assert describe({"machine": machine, "code": dict(code, commit=None)}).endswith("; auvjax 0.1.0")  # a wheel
    assert describe().startswith(machine_label(machine_info()))


def test_a_machine_reads_as_one_table_cell():
    assert machine_label({"cpu": "AMD EPYC", "isa": ["avx2", "fma"]}) == "AMD EPYC [avx2 fma]"
    assert machine_label(None) is None  # an older results.json


def test_the_code_is_named_by_its_commit_in_a_checkout():
    info = code_version()
    assert info["version"] == auvjax.__version__
    if (Path(ROOT) / ".git").exists():  # this test's own checkout (a fresh clone in CI)
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(auvjax.__file__).parent, capture_output=True,
                              text=True)
        if head.returncode == 0:  # (git may refuse a checkout another user owns: then no commit is named)
            assert info["commit"] == head.stdout.strip() and isinstance(info["dirty"], bool)
        else:
            assert info["commit"] is None
    assert made_by() == {"machine": machine_info(), "code": info}


def test_a_dataset_records_what_simulated_it(tmp_path):
    data = DataConfig(num_contexts=2, duration_s=50.0, series_length=10)
    ds = build_dataset(data, load_vehicle("dagon"), progress=False)
    write_dataset(tmp_path / "d.h5", ds)
    assert json.loads(read_dataset(tmp_path / "d.h5").made_by) == made_by()
