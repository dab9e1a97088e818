"""Faults and scale-out: skipped sweep jobs, resumed interrupted jobs, disk full and
unwritable folders, and data-parallel training on 2 (forced) CPU devices."""

import errno
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from auvjax.config import DataConfig
from auvjax.errors import ConfigError, DatasetError
from auvjax.provenance import code_version, describe, machine_info, made_by
from auvjax.vehicle import load_vehicle

from .conftest import ROOT
from .test_run import run


def logs(r):
    return r.stdout + r.stderr


def forest_pair_job(tmp_path):
    """The job of rf and rf_window on a two-point forest grid, data cached under ``tmp_path``."""
    from .test_run import compose_run

    grid = "{n_estimators:[20,50],max_depth:[12]}"
    return compose_run("model=[rf,rf_window]", f"model.rf.grid={grid}", f"model.rf_window.grid={grid}",
                       f"data.cache_dir={tmp_path / 'c'}")


def test_rerun_skips_a_completed_job_and_resumes_an_interrupted_one(tmp_path, caplog):
    from auvjax.run import train_and_evaluate

    from .test_run import compose_run

    out, cache = tmp_path / "job", tmp_path / "cache"
    args = ["auvjax.run", "experiment=smoke", "model=[rf,light_lstm]", f"hydra.run.dir={out}",
            f"data.cache_dir={cache}"]
    assert run(args).returncode == 0
    first = json.loads((out / "results.json").read_text())
    assert first["complete"] and set(first["models"]) == {"rf", "light_lstm"}
    assert first["machine"] == machine_info()  # the CLI's process ran on this machine, with these libraries
    assert first["code"] == code_version() and first["dataset_made_by"] == made_by()  # and simulated the data

    def rerun(*overrides):
        """The same job again, in process: the config composed from the same overrides
        (the CLI's ``hydra.*`` ones are not part of it) into the same folder."""
        caplog.clear()
        with caplog.at_level("INFO", logger="auvjax"):
            train_and_evaluate(compose_run("model=[rf,light_lstm]", f"data.cache_dir={cache}", *overrides), out)
        return caplog.text

    again = rerun()
    assert "skipping" in again and "already completed" in again
    assert json.loads((out / "results.json").read_text()) == first

    # as if the job had been killed after the forest, on a CPU without AVX2: results.json has rf
    # only and no completion
    elsewhere = dict(first["machine"], isa=["sse4_2", "avx"])
    partial = dict(first, complete=False, models={"rf": first["models"]["rf"]}, machine=elsewhere)
    (out / "results.json").write_text(json.dumps(partial))
    resumed = rerun()
    assert "reusing rf from the interrupted run" in resumed and "training light_lstm" in resumed
    assert f"on {describe()}" in resumed  # where it ran
    assert f"begun on another kind of machine (isa: ['sse4_2', 'avx'] -> {machine_info()['isa']})" in resumed
    final = json.loads((out / "results.json").read_text())
    assert final["complete"] and final["models"]["rf"] == first["models"]["rf"]
    assert final["machine"] == machine_info() and final["resumed_from_machine"] == elsewhere
    # the same seed gives the same gate again (in this process as in the CLI's)
    assert final["models"]["light_lstm"]["test_acc"] == first["models"]["light_lstm"]["test_acc"]

    # a changed config is never served stale results, nor resumed from the old config's checkpoint
    changed = rerun("train.seed=5")
    assert "another config" in changed and "skipping" not in changed
    assert "trained with other settings (seed = 0 there, 5 here): training from scratch" in changed
    history = json.loads((out / "history_light_lstm.json").read_text())
    assert history["resumed_from"] == 0 and history["settings"]["seed"] == 5


def test_a_job_killed_between_twins_resumes_the_second_from_the_first_ones_fit(tmp_path, caplog, monkeypatch):
    """The forest's fit makes rf_window's gate too (auvjax.gate.fit_twins); a job killed before
    rf_window's turn keeps that gate on disk, and the rerun scores it without fitting again: the
    rows those of an uninterrupted job, the kept copy gone once it is saved with the gates."""
    import auvjax.run
    from auvjax.run import train_and_evaluate

    from .test_run import compose_run

    cfg = compose_run("model=[rf,rf_window]", f"data.cache_dir={tmp_path / 'c'}")
    whole = train_and_evaluate(cfg, tmp_path / "whole")
    score = auvjax.run._score

    def killed_at_rf_window(gate, *, name, **kw):
        if name == "rf_window":
            raise KeyboardInterrupt  # (as a kill: the job stops there)
        return score(gate, name=name, **kw)

    out = tmp_path / "job"
    monkeypatch.setattr(auvjax.run, "_score", killed_at_rf_window)
    with pytest.raises(KeyboardInterrupt):
        train_and_evaluate(cfg, out)
    monkeypatch.setattr(auvjax.run, "_score", score)
    kept = out / "checkpoints" / "rf_window.from_rf"
    assert (kept / "gate.json").exists()
    with caplog.at_level("INFO", logger="auvjax"):
        resumed = train_and_evaluate(cfg, out)
    assert "reusing rf_window, made by rf's fit in the interrupted run" in caplog.messages
    assert not any(m.startswith("training rf") for m in caplog.messages)
    assert resumed["complete"] and not kept.exists()
    for name in ("rf", "rf_window"):
        for key in ("train_acc", "val_acc", "test_acc", "selected", "test_confusion_matrix", "fitted_with"):
            assert resumed["models"][name].get(key) == whole["models"][name].get(key), (name, key)
    # a job of another config never takes a kept gate of this one
    kept.parent.mkdir(parents=True, exist_ok=True)
    (out / "gates" / "rf_window").rename(kept)
    caplog.clear()
    with caplog.at_level("INFO", logger="auvjax"):
        train_and_evaluate(compose_run("model=[rf_window]", f"data.cache_dir={tmp_path / 'c'}"), out)
    assert not kept.exists() and "training rf_window" in caplog.messages


def test_a_job_killed_in_a_grid_search_resumes_it_after_the_last_scored_point(tmp_path, caplog, monkeypatch):
    """A job killed while the forest's grid search fits its second point resumes the search
    from checkpoints/rf (the first point's score and forest kept there): one fit more, the rows
    those of an uninterrupted job, and the search's folder gone once the gates are saved."""
    from auvjax.gate.forest import Forest
    from auvjax.run import train_and_evaluate

    cfg = forest_pair_job(tmp_path)
    whole = train_and_evaluate(cfg, tmp_path / "whole")
    assert not (tmp_path / "whole" / "checkpoints" / "rf").exists()
    fits, fit_forest = [], Forest.fit

    def killed_at_the_second_point(self, *args, **kwargs):
        fits.append(self.get_params()["n_estimators"])
        if fits == [20, 50]:
            raise KeyboardInterrupt  # (as a kill: the job stops there)
        return fit_forest(self, *args, **kwargs)
    monkeypatch.setattr(Forest, "fit", killed_at_the_second_point)
    out = tmp_path / "job"
    with pytest.raises(KeyboardInterrupt):
        train_and_evaluate(cfg, out)
    assert (out / "checkpoints" / "rf" / "search.json").exists()
    with caplog.at_level("INFO", logger="auvjax"):
        resumed = train_and_evaluate(cfg, out)
    assert fits == [20, 50, 50]
    assert f"resuming the rf grid search in {out / 'checkpoints' / 'rf'}: 1 of 2 points scored" in caplog.messages
    assert resumed["complete"] and not (out / "checkpoints" / "rf").exists()
    for name in ("rf", "rf_window"):
        for key in ("train_acc", "val_acc", "test_acc", "selected", "test_confusion_matrix", "fitted_with"):
            assert resumed["models"][name].get(key) == whole["models"][name].get(key), (name, key)


def test_interrupted_sweep_reruns_only_the_missing_jobs(tmp_path):
    sweep, cache = tmp_path / "sweep", tmp_path / "cache"
    args = ["auvjax.run", "-m", "experiment=smoke", "model=rf", "data.series_length=10,20",
            f"hydra.sweep.dir={sweep}", f"data.cache_dir={cache}"]
    assert run(args).returncode == 0
    jobs = sorted(p.parent for p in sweep.rglob("results.json"))
    assert len(jobs) == 2
    (jobs[1] / "results.json").unlink()  # the second job never finished
    r = run(args)
    assert r.returncode == 0
    assert logs(r).count("skipping") == 1 and str(jobs[0]) in logs(r)
    assert json.loads((jobs[1] / "results.json").read_text())["complete"]


def test_no_disk_space_is_refused_before_any_work(tmp_path, monkeypatch):
    import shutil

    from auvjax import run as run_mod

    class Usage:
        free = 200_000_000  # 200 MB: room for the gates, not for the D100 dataset

    monkeypatch.setattr(shutil, "disk_usage", lambda path: Usage)
    data = DataConfig(num_contexts=100, duration_s=40_000.0, cache_dir=str(tmp_path / "cache"))
    with pytest.raises(ConfigError, match="not enough free disk space in .*cache: the job needs about 528 MB, "
                                          "200 MB are free"):
        run_mod.check_free_space(tmp_path / "out", data, load_vehicle("dagon"), 2)
    Usage.free = 1_000_000_000
    run_mod.check_free_space(tmp_path / "out", data, load_vehicle("dagon"), 2)


def test_a_full_disk_while_writing_leaves_no_file_and_a_clear_error(tmp_path, monkeypatch):
    import h5py

    from auvjax.dataset import write_dataset
    from auvjax.generate import build_dataset

    ds = build_dataset(DataConfig(num_contexts=2, duration_s=1000.0), load_vehicle("dagon"), progress=False)

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(h5py.Group, "create_dataset", full)
    target = tmp_path / "d.h5"
    with pytest.raises(DatasetError, match="could not write the dataset .*No space left on device"):
        write_dataset(target, ds)
    assert os.listdir(tmp_path) == []  # neither the target nor a partial file


def test_a_full_disk_while_saving_a_gate_is_one_line_and_the_rerun_resumes(tmp_path, caplog, monkeypatch, capsys):
    """The disk fills up while the job pickles a forest gate: one line on stderr that names the
    file, exit 2, no half-written pickle left to fill the disk further, the grid search's
    progress kept; the rerun, with space again, fits no forest and completes."""
    import pickle

    from auvjax._cli import clean_errors
    from auvjax.gate.forest import Forest
    from auvjax.run import train_and_evaluate

    cfg = forest_pair_job(tmp_path)
    dump, out = pickle.dump, tmp_path / "job"

    def full_disk(obj, f, *args, **kwargs):  # a gate's pickle, not the search's point_<j>.pkl
        if os.path.basename(f.name) == "estimator.pkl.tmp":
            f.write(b"\x80" * 1000)
            raise OSError(errno.ENOSPC, "No space left on device")
        return dump(obj, f, *args, **kwargs)

    def no_room_to_link(source, target):  # (a full directory block: linking fails too)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pickle, "dump", full_disk)
    monkeypatch.setattr(os, "link", no_room_to_link)
    with pytest.raises(SystemExit) as stop:
        clean_errors(train_and_evaluate)(cfg, out)
    assert stop.value.code == 2
    saved = out / "checkpoints" / "rf_window.from_rf" / "estimator.pkl"  # the twin's gate, saved first
    assert capsys.readouterr().err.splitlines()[-1] == (  # (after the simulation's progress bar)
        f"auvjax: error: could not write {saved}: No space left on device; free some space there and run the "
        "same command again (a job resumes from what it saved)")
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    assert (out / "checkpoints" / "rf" / "search.json").exists()
    monkeypatch.undo()
    fits, fit_forest = [], Forest.fit
    monkeypatch.setattr(Forest, "fit", lambda self, *a, **k: fits.append(1) or fit_forest(self, *a, **k))
    with caplog.at_level("INFO", logger="auvjax"):
        resumed = train_and_evaluate(cfg, out)
    assert fits == [] and resumed["complete"] and set(resumed["models"]) == {"rf", "rf_window"}
    assert f"resuming the rf grid search in {out / 'checkpoints' / 'rf'}: 2 of 2 points scored" in caplog.messages


def test_a_full_disk_anywhere_is_one_line_and_an_atomic_write_keeps_the_previous_file(tmp_path, monkeypatch,
                                                                                      capsys):
    """A full disk (or quota) that no auvjax writer saw (orbax, matplotlib) is one line too;
    the atomic text writer keeps the file it was replacing and deletes its temporary file."""
    from pathlib import Path

    from auvjax._cli import clean_errors
    from auvjax.errors import OutOfSpaceError
    from auvjax.files import write_text_atomic

    def plot():
        raise RuntimeError("saving failed") from OSError(errno.EDQUOT, "Disk quota exceeded", "/out/fit.png")

    with pytest.raises(SystemExit) as stop:
        clean_errors(plot)()
    assert stop.value.code == 2
    assert capsys.readouterr().err.startswith("auvjax: error: could not write /out/fit.png: Disk quota exceeded;")
    target = write_text_atomic(tmp_path / "report.json", "{}")
    write_text = Path.write_text

    def full(self, text, *a, **k):
        write_text(self, text[:3], *a, **k)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OutOfSpaceError, match=f"could not write {target}: No space left on device"):
        write_text_atomic(target, '{"a": 1}')
    assert os.listdir(tmp_path) == ["report.json"] and target.read_text() == "{}"


def test_a_job_killed_while_writing_results_keeps_the_previous_results(tmp_path, monkeypatch):
    """results.json is what a rerun resumes from: a kill in the middle of writing it leaves the
    previous file whole, not a truncated one that would make the rerun start from scratch."""
    from pathlib import Path

    from auvjax.run import _write_results

    row = {"per_sample": False, "train_acc": 1.0, "val_acc": 0.9, "test_acc": 0.8, "epochs": 3,
           "train_time_s": 1.0, "predict_time_per_window_s": 1e-4, "num_params": 10}
    first = {"experiment": "x", "num_classes": 3, "series_length": 10, "noise_std": 0.0, "models": {"rf": row}}
    _write_results(tmp_path, first)
    write_text = Path.write_text

    def killed_halfway(self, text, *a, **k):
        write_text(self, text[: len(text) // 2], *a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", killed_halfway)
    with pytest.raises(KeyboardInterrupt):
        _write_results(tmp_path, {**first, "models": {"rf": row, "mlp": row}})
    monkeypatch.undo()
    assert json.loads((tmp_path / "results.json").read_text()) == first
    assert "| rf |" in (tmp_path / "results.md").read_text()


def test_reports_tables_and_vehicles_survive_a_kill_while_writing(tmp_path, monkeypatch):
    """Every small output (identify's report and CSV, collect's tables, vehicle YAML) goes
    through one atomic writer: a kill mid-write keeps the previous file whole."""
    from pathlib import Path

    from auvjax.files import write_csv_atomic, write_text_atomic
    from auvjax.vehicle import load_vehicle, save_vehicle

    dagon = load_vehicle("dagon")
    save_vehicle(dagon, tmp_path / "v.yaml")
    write_csv_atomic(tmp_path / "t.csv", ["a", "b"], [[1, None], [2.5, "x"]])
    write_text_atomic(tmp_path / "r.json", '{"ok": 1}')
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert before["t.csv"] == b"a,b\r\n1,\r\n2.5,x\r\n"  # what csv.writer writes to a file
    write_text = Path.write_text

    def killed_halfway(self, text, *a, **k):
        write_text(self, text[: len(text) // 2], *a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", killed_halfway)
    for write in (lambda: save_vehicle(dagon.replace(name="other"), tmp_path / "v.yaml"),
                  lambda: write_csv_atomic(tmp_path / "t.csv", ["a"], [[3]]),
                  lambda: write_text_atomic(tmp_path / "r.json", '{"ok": 2}')):
        with pytest.raises(KeyboardInterrupt):
            write()
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if not p.name.endswith(".tmp")} == before
    assert load_vehicle(tmp_path / "v.yaml").name == dagon.name


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_output_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    r = run(["auvjax.run", "experiment=smoke", f"hydra.run.dir={ro / 'x'}"])
    assert r.returncode == 2 and "is not writable" in r.stderr and "Traceback" not in r.stderr


def test_unwritable_output_path_is_refused(tmp_path):
    # works as root too: a regular file where the output folder should be
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = run(["auvjax.run", "experiment=smoke", f"hydra.run.dir={blocker / 'out'}",
             f"data.cache_dir={tmp_path / 'c'}"])
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "cannot create the output folder" in r.stderr and "is not a directory" in r.stderr


@pytest.mark.slow
def test_data_parallel_epoch_of_thousands_of_steps_does_not_deadlock():
    # a D100-sized epoch (1,868 steps of 128 windows): with every step dispatched ahead,
    # XLA:CPU host devices stalled in the first gradient all-reduce and aborted the process
    script = textwrap.dedent("""
        import os
        os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
        import numpy as np
        from auvjax.gate.models import build_model
        from auvjax.gate.train import TrainConfig, train_network
        rng = np.random.default_rng(0)
        X = rng.normal(size=(239_100, 100, 9)).astype(np.float32)
        y = rng.integers(0, 100, len(X))
        _, hist = train_network(build_model("light_lstm", 100), X, y, X[:512], y[:512],
                                TrainConfig(max_epochs=1, batch_size=128, learning_rate=2e-3, progress=False))
        assert len(hist.epoch) == 1 and np.isfinite(hist.train_loss[0])
        print("ok")
    """)
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and "ok" in r.stdout, r.stdout + r.stderr[-3000:]


def test_data_parallel_training_on_two_devices_matches_one_device(tmp_path):
    import jax

    from auvjax.gate import fit

    from .toys import toy

    script = textwrap.dedent("""
        import os, sys
        os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
        import jax, numpy as np
        from auvjax.errors import ConfigError
        from auvjax.gate import fit
        from tests.toys import toy
        assert jax.device_count() == 2
        X, y = toy(n_per_class=32)
        Xv, yv = toy(n_per_class=10, seed=1)
        kw = dict(model="light_lstm", max_epochs=3, batch_size=16, progress=False, seed=2)
        two = fit(X, y, Xv, yv, devices=2, **kw)
        np.savez(sys.argv[1], val_loss=two.history.val_loss, *map(np.asarray, jax.tree.leaves(two.params)))
        two.save(sys.argv[2])  # its arrays replicated over the two devices
        try:
            fit(X, y, Xv, yv, devices=2, **{**kw, "batch_size": 15})
        except ConfigError as exc:
            assert "divisible by the 2 devices" in str(exc)
        else:
            raise AssertionError("odd batch accepted")
        try:
            fit(X, y, Xv, yv, devices=3, **kw)
        except ConfigError as exc:
            assert "train.devices must be in 1..2" in str(exc)
        else:
            raise AssertionError("3 devices accepted")
        print("ok")
    """)
    r = subprocess.run([sys.executable, "-c", script, str(tmp_path / "two.npz"), str(tmp_path / "gate")], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "ok" in r.stdout, r.stdout + r.stderr[-3000:]
    # the one-device run, in this process (one device)
    assert jax.device_count() == 1
    X, y = toy(n_per_class=32)
    Xv, yv = toy(n_per_class=10, seed=1)
    one = fit(X, y, Xv, yv, model="light_lstm", max_epochs=3, batch_size=16, progress=False, seed=2)
    two = np.load(tmp_path / "two.npz")
    a = jax.tree.leaves(one.params)
    err = max(float(np.abs(np.asarray(p) - two[f"arr_{i}"]).max()) for i, p in enumerate(a))
    assert err < 1e-4, err
    np.testing.assert_allclose(one.history.val_loss, two["val_loss"], rtol=1e-4)
    # the gate saved on two devices loads in this one-device process (orbax's topology mismatch before)
    from auvjax.gate import load

    for i, p in enumerate(jax.tree.leaves(load(tmp_path / "gate").params)):
        np.testing.assert_array_equal(np.asarray(p), two[f"arr_{i}"])


def test_dataset_cache_never_serves_a_partial_file(tmp_path):
    """A generation killed mid-write leaves only a hidden .partial file; the next run regenerates."""
    from auvjax.generate import cache_key, cached_dataset

    data = DataConfig(num_contexts=2, duration_s=1000.0, cache_dir=str(tmp_path))
    veh = load_vehicle("dagon")
    # a half-written file at the cache path itself (e.g. copied in by hand): rejected, regenerated
    target = tmp_path / f"dataset-{cache_key(data, veh)}.h5"
    target.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    ds, path, reused = cached_dataset(data, veh, progress=False)
    assert path == target and not reused and ds.states.shape == (2, 1000, 15)
    assert np.isfinite(ds.states).all()
    ds2, _, reused2 = cached_dataset(data, veh, progress=False)
    assert reused2
