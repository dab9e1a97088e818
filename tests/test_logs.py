"""The real-log loader: splitting into runs and clear errors for bad input."""

import h5py
import numpy as np
import pytest

from auvjax.errors import ConfigError, LogError
from auvjax.logs import load_log

HEADER = ",".join(["run", "u", "v", "r", "th1", "th2", "th3", "udot", "vdot", "rdot"])


def write_csv(path, rows, header=HEADER):
    path.write_text(header + "\n" + "\n".join(",".join(str(x) for x in row) for row in rows) + "\n")
    return path


def rows(run_lengths, rng=np.random.default_rng(0)):
    out = []
    for run, n in run_lengths:
        for _ in range(n):
            out.append([run, *np.round(rng.normal(size=9), 4)])
    return out


def test_runs_are_split_and_never_joined(tmp_path):
    log = load_log(write_csv(tmp_path / "a.csv", rows([(1, 5), (2, 7), (4, 3)])), sample_period_s=0.5)
    assert log.run_ids == [1, 2, 4]
    assert [len(r) for r in log.runs] == [5, 7, 3]
    np.testing.assert_allclose(log.runs[1].t, np.arange(7) * 0.5)  # time restarts in every run
    assert log.runs[0].nu.shape == (5, 3) and log.runs[0].cmd.shape == (5, 3)
    assert log.runs[0].nu_dot.shape == (5, 3)
    assert log.select([2]).run_ids == [2]
    with pytest.raises(LogError, match="runs \\[9\\]"):
        log.select([9])


def test_time_column_and_optional_accelerations(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("t,u,v,r,th1,th2,th3\n0,0,0,0,1,1,1\n0.2,0,0,0,1,1,1\n0.4,0,0,0,1,1,1\n")
    log = load_log(p)
    assert log.runs[0].nu_dot is None and log.sample_period_s == pytest.approx(0.2)


@pytest.mark.parametrize("case,match", [
    ("missing", "missing required column.*'th3'"),
    ("nan", "column 'v', row 3: value nan"),
    ("inf", "column 'rdot', row 2: value inf"),
    ("text", "column 'u', row 1: not a number"),
    ("short", "run 2 .* has 1 samples"),
    ("time", "column 't', row 3: time is not increasing"),
    ("gap", "column 't', row 4: a time step of 1 s in run 0, where the log's sample period is 0.25 s"),
    ("empty", "empty file"),
    ("header_only", "no data rows"),
    ("split_run", "run 1 appears in two separate blocks"),
    ("ragged", "row 2 has 3 fields"),
    ("binary", "not UTF-8"),
])
def test_bad_logs_name_file_column_and_row(tmp_path, case, match):
    p = tmp_path / f"{case}.csv"
    good = rows([(1, 4), (2, 4)])
    if case == "missing":
        write_csv(p, [r[:-4] + r[-3:] for r in good], header=HEADER.replace(",th3", ""))
    elif case in ("nan", "inf"):
        good[2 if case == "nan" else 1][2 if case == "nan" else 9] = case
        write_csv(p, good)
    elif case == "text":
        good[0][1] = "fast"
        write_csv(p, good)
    elif case == "short":
        write_csv(p, rows([(1, 4), (2, 1)]))
    elif case == "time":
        p.write_text("t,u,v,r,th1,th2,th3\n0,0,0,0,1,1,1\n1,0,0,0,1,1,1\n0.5,0,0,0,1,1,1\n")
    elif case == "gap":  # a sample dropped at row 4 (session 55: the fits joined the two stretches)
        p.write_text("t,u,v,r,th1,th2,th3\n" + "".join(f"{t},0,0,0,1,1,1\n" for t in (0, 0.25, 0.5, 1.5, 1.75, 2)))
    elif case == "empty":
        p.write_text("")
    elif case == "header_only":
        p.write_text(HEADER + "\n")
    elif case == "split_run":
        write_csv(p, rows([(1, 3), (2, 3), (1, 3)]))
    elif case == "ragged":
        p.write_text(HEADER + "\n" + ",".join(["1"] * 10) + "\n1,2,3\n")
    elif case == "binary":
        p.write_bytes(b"\xff\xfe\x00run,u\n\x80\x81")
    before = p.read_bytes()
    with pytest.raises(LogError, match=match) as info:
        load_log(p, min_run_samples=2)
    assert str(p) in str(info.value)
    assert p.read_bytes() == before  # input never modified


def test_hdf5_logs(tmp_path):
    p = tmp_path / "log.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("log")
        for name in ["run", "u", "v", "r", "th1", "th2", "th3"]:
            g[name] = np.r_[np.ones(5), 2 * np.ones(6)] if name == "run" else np.arange(11.0)
    log = load_log(p)
    assert log.run_ids == [1, 2] and log.runs[1].nu_dot is None
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5 at all")
    with pytest.raises(LogError, match="not a readable HDF5 log"):
        load_log(bad)
    with h5py.File(tmp_path / "ragged.h5", "w") as f:
        f["u"], f["v"] = np.arange(3.0), np.arange(4.0)
    with pytest.raises(LogError, match="different lengths"):
        load_log(tmp_path / "ragged.h5")


def test_columns_the_model_does_not_use_may_hold_anything(tmp_path):
    """A user's log often carries more than u v r and the commands (a timestamp string, a mode
    label, an image array): those columns are not read, so they neither fail nor slow the load."""
    good = rows([(1, 4), (2, 5)])
    csv_log = write_csv(tmp_path / "extra.csv", [[*r, "2026-12-20T05:00", "hover"] for r in good],
                        header=HEADER + ",stamp,mode")
    ref = load_log(write_csv(tmp_path / "plain.csv", good))
    log = load_log(csv_log)
    assert log.run_ids == [1, 2]
    np.testing.assert_array_equal(log.runs[1].nu, ref.runs[1].nu)
    with h5py.File(tmp_path / "extra.h5", "w") as f:
        for j, name in enumerate(HEADER.split(",")):
            f[name] = np.array([r[j] for r in good], float)
        f["mode"] = np.array([b"hover"] * len(good))  # not numeric
        f["camera"] = np.zeros((len(good), 2, 2))  # not 1-D
    np.testing.assert_array_equal(load_log(tmp_path / "extra.h5").runs[1].cmd, ref.runs[1].cmd)
    # a file without the required columns says so, whatever else it holds
    other = tmp_path / "passwd.csv"
    other.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"
                     "user:x:1000:1000:A User,Room 1,,:/home/user:/bin/bash\n")  # ragged rows too
    with pytest.raises(LogError, match=r"missing required column\(s\) \['u', 'v', 'r', 'th1', 'th2', 'th3'\]"):
        load_log(other)


def test_a_log_with_column_names_of_its_own_is_read_through_a_column_map(tmp_path):
    """``columns`` gives the log's name of each column auvjax reads (the rest keep theirs): the
    runs are those of the same log under auvjax's names, and the command columns keep auvjax's
    names. A map naming no such column, two columns read from one, or a mapped column the log
    lacks is said, naming the map or both names."""
    good = rows([(1, 4), (2, 5)])
    own = HEADER.replace("run", "trial").replace("u,", "surge_mps,", 1)
    own = own.replace("th1", "port").replace("rdot", "yaw_acc")
    ref = load_log(write_csv(tmp_path / "plain.csv", good))
    p = write_csv(tmp_path / "own.csv", good, header=own)
    columns = {"run": "trial", "u": "surge_mps", "th1": "port", "rdot": "yaw_acc"}
    log = load_log(p, columns=columns)
    assert log.run_ids == [1, 2] and log.command_columns == ("th1", "th2", "th3")
    for a, b in zip(log.runs, ref.runs):
        for field in ("t", "nu", "cmd", "nu_dot"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    with pytest.raises(LogError, match=r"missing required column\(s\) \['u', 'th1'\]"):
        load_log(p)  # (the log's accelerations then are not all there: read without them)
    with pytest.raises(LogError, match=r"missing required column\(s\) \['surge'\] \(read for \['u'\]\)"):
        load_log(p, columns={**columns, "u": "surge"})
    with pytest.raises(ConfigError, match=r"\['x'\] not among the columns a log is read for: \['u', 'v'"):
        load_log(p, columns={"x": "surge_mps"})
    with pytest.raises(ConfigError, match=r"\['u', 'v'\] would all read the log's column 'v'"):
        load_log(p, columns={**columns, "u": "v"})
    with pytest.raises(ConfigError, match="non-empty strings"):
        load_log(p, columns={**columns, "u": " "})


def test_a_log_in_other_units_is_said_and_read_as_it_is(tmp_path):
    """A yaw rate in deg/s, a speed in cm/s or PWM pulse widths as commands look like no
    hovering vehicle's SI log: each is one line naming the column, its largest value and its
    run; the log is still read unconverted. A log in SI units within the commands' limits (the
    real Dagon logs too: tests/test_dagon.py) gives none."""
    from auvjax.logs import unit_warnings

    good = [[run, 0.3, -0.2, 0.9, 12.5, -13.5, 3.0, 0, 0, 0] for run in (1, 2) for _ in range(3)]
    log = load_log(write_csv(tmp_path / "si.csv", good))
    assert unit_warnings(log, [13.0] * 3) == [] and unit_warnings(log) == []
    other = [[run, 30.0, -0.2, 51.6 * (run == 2), 1500 + 100 * run, -13.5, 3.0, 0, 0, 0]
             for run in (1, 2) for _ in range(3)]
    odd = load_log(write_csv(tmp_path / "odd.csv", other))
    lines = unit_warnings(odd, [13.0] * 3)
    assert len(lines) == 3 and all(line.startswith(str(tmp_path / "odd.csv")) for line in lines)
    assert "u reaches 30 (run 1), more than any hovering vehicle moves (10 m/s; in cm/s?)" in lines[0]
    assert "r reaches 51.6 (run 2)" in lines[1] and "deg/s?" in lines[1]
    assert "command th1 reaches 1700 (run 2), 131 times its thruster's command_limit 13" in lines[2]
    assert odd.runs[1].nu[0, 2] == 51.6  # (not converted)


def test_a_gates_windows_from_labelled_log_runs():
    """``log_windows``: a run's windows are its samples (the features by name, commands by the
    log's names), one label per run, none across two runs; a run without accelerations gets
    central differences of its velocities; unlabelled runs and unknown features are said."""
    from auvjax.errors import ConfigError
    from auvjax.logs import Log, Run
    from auvjax.windows import log_windows

    rng = np.random.default_rng(0)
    t = np.arange(50) * 0.5
    nu = np.cumsum(rng.normal(size=(50, 3)), 0)
    runs = (Run(3, t, nu, rng.normal(size=(50, 2)), rng.normal(size=(50, 3))),
            Run(7, t[:23], nu[:23], rng.normal(size=(23, 2)), None))
    log = Log(runs, "own.csv", 0.5, ("port", "stbd"))
    w = log_windows(log, {3: 1, 7: 0}, ["stbd", "rdot", "u"], 10, stride=4)
    assert w.X.shape == (11 + 4, 10, 3) and w.y.tolist() == [1] * 11 + [0] * 4
    np.testing.assert_array_equal(w.X[1], np.c_[runs[0].cmd[4:14, 1], runs[0].nu_dot[4:14, 2], nu[4:14, 0]])
    diff = (nu[2:16, 2] - nu[0:14, 2]) / 1.0  # central differences inside the run (2 dt = 1 s)
    np.testing.assert_allclose(w.X[11 + 1, :, 1], diff[3:13])
    assert log_windows(log.select([7]), {7: 2}, ["u"], 23).X.shape == (1, 23, 1)
    with pytest.raises(ConfigError, match=r"runs \[7\] have no label"):
        log_windows(log, {3: 1}, ["u"], 10)
    with pytest.raises(ConfigError, match=r"no column for features \['th1'\]"):
        log_windows(log, {3: 1, 7: 0}, ["u", "th1"], 10)
    with pytest.raises(ConfigError, match="all shorter than one window of 60"):
        log_windows(log, {3: 1, 7: 0}, ["u"], 60)


def test_a_log_resampled_to_another_period():
    """``Log.resampled``: linear interpolation at the new sample times of each run (exact on
    linear signals), accelerations differenced at the log's own rate first where it has none;
    a run too short for two new samples is said."""
    from auvjax.logs import Log, Run

    t = np.arange(13) * 0.25  # 0 .. 3 s
    lin = np.stack([1 + 2 * t, -t, 0.5 * t], -1)
    runs = (Run(1, t, lin, np.c_[t, 3 * t], None), Run(2, t[:5] + 7.0, lin[:5], np.c_[t, t][:5], lin[:5] * 0 + 2))
    out = Log(runs, "fast.csv", 0.25, ("a", "b")).resampled(1.0)
    assert out.sample_period_s == 1.0 and [len(r) for r in out.runs] == [4, 2]
    np.testing.assert_allclose(out.runs[0].t, [0, 1, 2, 3])
    np.testing.assert_allclose(out.runs[0].nu, lin[::4], atol=1e-12)
    np.testing.assert_allclose(out.runs[0].cmd[:, 1], 3 * np.arange(4.0), atol=1e-12)
    np.testing.assert_allclose(out.runs[0].nu_dot, np.tile([2.0, -1.0, 0.5], (4, 1)), atol=1e-12)  # (differenced)
    np.testing.assert_allclose(out.runs[1].t, [7, 8])
    np.testing.assert_allclose(out.runs[1].nu_dot, 2.0)
    with pytest.raises(LogError, match=r"run 2 \(1 s\) is shorter than two samples at 2 s"):
        Log(runs, "fast.csv", 0.25, ("a", "b")).resampled(2.0)
