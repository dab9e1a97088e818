"""Property-based fuzzing of the loaders: any malformed input gives an auvjax error, never a raw one."""

import string

import h5py
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvjax.dataset import read_dataset
from auvjax.errors import AuvjaxError
from auvjax.logs import load_log

COLUMNS = ["run", "u", "v", "r", "th1", "th2", "th3", "udot", "vdot", "rdot", "t", "junk", "ü"]
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.text(alphabet=string.printable, max_size=6),
    st.sampled_from(["", "nan", "inf", "-inf", "1e400", "0x1F", "1,5", "\u00e9", "NULL"]),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.lists(st.sampled_from(COLUMNS), min_size=0, max_size=12, unique=True),
       rows=st.lists(st.lists(cells, min_size=0, max_size=13), max_size=12),
       raw=st.binary(max_size=40), use_raw=st.booleans())
def test_csv_loader_never_raises_raw_errors(tmp_path, header, rows, raw, use_raw):
    path = tmp_path / "fuzz.csv"
    if use_raw:
        path.write_bytes(raw)
    else:
        path.write_text(",".join(header) + "\n" + "\n".join(",".join(r) for r in rows), encoding="utf-8")
    before = path.read_bytes()
    try:
        log = load_log(path, min_run_samples=1)
        for run in log.runs:  # what loads is finite and well-formed
            assert np.isfinite(run.nu).all() and np.isfinite(run.cmd).all()
            assert run.nu.shape[0] == run.cmd.shape[0] == run.t.shape[0] >= 1
    except AuvjaxError as exc:
        assert str(path) in str(exc) or "sample_period" in str(exc)
    assert path.read_bytes() == before


def _valid_dataset(path):
    with h5py.File(path, "w") as f:
        f.attrs.update({"format": "auvjax.dataset", "format_version": 1, "sample_rate_hz": 1.0, "seed": 0,
                        "config": "", "auvjax_version": "0"})
        s = f.create_dataset("states", data=np.zeros((2, 5, 9)))
        s.attrs["columns"] = '["u","v","r","udot","vdot","rdot","x","y","psi"]'
        f["labels"] = np.arange(2)
        f.create_dataset("descriptions", data=np.array(["a", "b"], dtype=object), dtype=h5py.string_dtype())
        f["time"] = np.arange(5.0)


mutations = st.sampled_from([
    ("del", "states"), ("del", "labels"), ("del", "time"), ("del", "descriptions"),
    ("shape", "states"), ("shape", "labels"), ("shape", "time"), ("dtype", "states"), ("dtype", "labels"),
    ("nan", "states"), ("huge", "states"), ("attr", "format"), ("attr", "format_version"),
    ("attr", "sample_rate_hz"), ("columns", "bad"), ("columns", "short"), ("columns", "nonutf8"),
    ("time", "backwards"), ("truncate", ""), ("garbage", ""),
])


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(muts=st.lists(mutations, min_size=1, max_size=3), cut=st.floats(0.0, 0.99))
def test_dataset_reader_never_raises_raw_errors(tmp_path, muts, cut):
    path = tmp_path / "fuzz.h5"
    _valid_dataset(path)
    for kind, name in muts:
        if kind in ("truncate", "garbage"):
            data = path.read_bytes()
            path.write_bytes(data[: int(len(data) * cut)] if kind == "truncate" else b"\x89HDF" + data[::7][:200])
            break
        with h5py.File(path, "a") as f:
            if kind == "del" and name in f:
                del f[name]
            elif kind == "shape" and name in f:
                del f[name]
                f[name] = np.zeros((3, 3)) if name != "states" else np.zeros(7)
            elif kind == "dtype" and name in f:
                shape = f[name].shape
                del f[name]
                f.create_dataset(name, data=np.full(shape, "x", dtype=object), dtype=h5py.string_dtype())
            elif kind == "nan" and "states" in f and f["states"].ndim == 3 and f["states"].dtype.kind == "f":
                f["states"][0, 0, 0] = np.nan
            elif kind == "huge" and "states" in f and f["states"].ndim == 3 and f["states"].dtype.kind == "f":
                f["states"][1, 1, 1] = 1e308
            elif kind == "attr":
                f.attrs[name] = "garbage" if name != "sample_rate_hz" else 0.0
            elif kind == "columns" and "states" in f:
                f["states"].attrs["columns"] = {"bad": "[1, 2", "short": '["u"]',
                                                "nonutf8": np.bytes_(b"\xff\xfe")}[name]
            elif kind == "time" and "time" in f and f["time"].ndim == 1 and f["time"].dtype.kind == "f":
                f["time"][-1] = -1.0
    before = path.read_bytes()
    try:
        ds = read_dataset(path)
        assert np.isfinite(ds.states).all() and ds.states.ndim == 3
    except AuvjaxError as exc:
        assert str(path) in str(exc)
    assert path.read_bytes() == before
