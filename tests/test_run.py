"""The main job (python -m auvjax.run), sweeps and auvjax.collect."""

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT, with_thruster_names

KEYS = {"train_acc", "val_acc", "test_acc", "epochs", "train_time_s", "num_params", "predict_time_per_window_s",
        "per_sample"}


def run(args, timeout=600):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def compose_run(*overrides, experiment="smoke"):
    """The main job's config, composed as ``python -m auvjax.run experiment=... OVERRIDES`` would."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=os.path.join(ROOT, "conf"), version_base="1.3"):
        return compose("config", overrides=[f"experiment={experiment}", *overrides])


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def test_smoke_runs_the_whole_pipeline(tmp_path, cache, caplog):
    from auvjax.run import train_and_evaluate

    out = tmp_path / "smoke"
    r = run(["auvjax.run", "experiment=smoke", f"hydra.run.dir={out}", f"data.cache_dir={cache}"])
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    assert res["experiment"] == "smoke" and res["num_classes"] == 3 and res["series_length"] == 20
    assert set(res["models"]) == {"lstm", "light_lstm", "mlp", "svm", "rf", "mlp_window", "svm_window",
                                  "rf_window", "minirocket"}
    for name, m in res["models"].items():
        assert KEYS <= set(m), name
        assert 0.0 <= m["test_acc"] <= 1.0
    assert res["models"]["lstm"]["num_params"] == 662_531
    for fig in ("val_accuracy.png", "train_time.png", "confusion_lstm.png", "confusion_rf.png"):
        assert (out / fig).stat().st_size > 5_000, fig
    assert "| lstm |" in (out / "results.md").read_text()
    assert (out / "history_light_lstm.json").exists()
    # a refused rerun in the same folder keeps the finished job's Hydra record (Hydra rewrites it
    # before the job starts; the entry point puts it back), and results.json records what
    # auvjax.collect groups runs by, so no collected row changes
    from auvjax.collect import load_rows

    assert res["vehicle"] == "dagon" and res["generation"]["duration_s"] == 3000
    rows, record = load_rows(out), {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()}
    r = run(["auvjax.run", "experiment=smoke", "data.duration_s=-1", f"hydra.run.dir={out}", f"data.cache_dir={cache}"])
    assert r.returncode == 2 and "data.duration_s must be positive" in r.stderr and "Traceback" not in r.stderr
    assert {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()} == record
    assert load_rows(out) == rows
    # a second job (in process) reuses the cached dataset (same generating config),
    # and a model can be selected and scored on a few spread windows a class
    with caplog.at_level("INFO", logger="auvjax"):
        train_and_evaluate(compose_run("model=rf", "++model.rf.eval_windows_per_class=2",
                                       f"data.cache_dir={cache}"), tmp_path / "again")
    assert "reusing cached dataset" in caplog.text
    rf = json.loads((tmp_path / "again" / "results.json").read_text())["models"]["rf"]
    assert rf["eval_windows"] == {"per_class": 2, "train": 6, "val": 6, "test": 6}
    assert sum(map(sum, rf["test_confusion_matrix"])) == 6 * 20  # per-sample: 6 windows of 20


def test_multirun_sweep_and_collect(tmp_path, cache):
    """A sweep whose jobs run in two worker processes (Hydra's joblib launcher, which pickles the
    task function into them: before session 53 it failed to load there), then collected."""
    sweep = tmp_path / "sweep"
    r = run(["auvjax.run", "-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "experiment=smoke",
             "data.series_length=10,20", "model=light_lstm", f"hydra.sweep.dir={sweep}", f"data.cache_dir={cache}"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in r.stdout + r.stderr
    assert len(list(sweep.rglob("results.json"))) == 2
    c = subprocess.run([sys.executable, "-m", "auvjax.collect", str(sweep)], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert c.returncode == 0, c.stderr
    out = sweep / "collected"
    assert (out / "fig4_val_acc_vs_series_length.png").stat().st_size > 5_000
    for t in ("table2", "table3", "table4", "comparison"):
        assert (out / f"{t}.md").exists() and (out / f"{t}.csv").exists()
    assert "light_lstm" in (out / "table2.md").read_text()
    rows = (out / "all_runs.csv").read_text().splitlines()
    assert len(rows) == 3  # header + two jobs
    from auvjax.provenance import machine_info, machine_label

    with (out / "all_runs.csv").open() as fh:  # which kind of machine ran each job
        assert {r["machine"] for r in csv.DictReader(fh)} == {machine_label(machine_info())}


def test_collect_reports_the_training_stride(tmp_path):
    from auvjax.collect import collect

    def job(d, stride_in_results, hydra_stride, val):
        res = {"experiment": "ten_classes", "num_classes": 10, "series_length": 100, "noise_std": 0.0,
               "models": {"light_lstm": {"train_acc": 1.0, "val_acc": val, "test_acc": val, "epochs": 3,
                                         "train_time_s": 1.0, "num_params": 10}}}
        if stride_in_results:
            res["stride"] = stride_in_results
        (d / "clean").mkdir(parents=True)
        (d / "clean" / "results.json").write_text(json.dumps(res))
        (d / ".hydra").mkdir()
        (d / ".hydra" / "config.yaml").write_text(f"data:\n  stride: {hydra_stride}\n")

    job(tmp_path / "paper", None, "null", 0.9)  # stride = series length
    job(tmp_path / "overlap", None, 10, 0.95)  # an older results.json: the stride from .hydra
    job(tmp_path / "new", 25, "null", 0.8)  # results.json says it
    capped = {"experiment": "hundred_classes", "num_classes": 100, "series_length": 100, "noise_std": 0.0,
              "models": {"svm": {"train_acc": 0.5, "val_acc": 0.4, "test_acc": 0.4, "per_sample": True,
                                 "eval_windows": {"per_class": 5, "train": 500, "val": 500, "test": 500}}}}
    (tmp_path / "capped").mkdir()
    (tmp_path / "capped" / "results.json").write_text(json.dumps(capped))
    fresh = {"experiment": "ten_classes", "num_classes": 10, "series_length": 100, "noise_std": [0.1, 0.2],
             "stride": 10, "models": {"light_lstm": {"train_acc": 1.0, "val_acc": 0.9, "test_acc": 0.9,
                                                     "train_noise": "resample", "ema_decay": 0.999,
                                                     "monitor": "val_acc", "clip_norm": 1.0,
                                                     "weight_decay": 0.05}}, "train_jitter": 9}
    fresh["machine"] = {"cpu": "AMD EPYC", "isa": ["avx2", "fma"]}  # two kinds of machine, and older runs
    (tmp_path / "fresh").mkdir()
    (tmp_path / "fresh" / "results.json").write_text(json.dumps(fresh))
    older_ema = {"experiment": "three_classes", "num_classes": 3, "series_length": 100, "noise_std": 0.0,
                 "stride": 100, "models": {"lstm": {"train_acc": 1.0, "val_acc": 0.9, "test_acc": 0.9}},
                 "machine": {"cpu": "Intel Xeon", "isa": ["avx2", "fma", "avx512f"]}}
    (tmp_path / "older_ema" / ".hydra").mkdir(parents=True)  # ema_decay only in the Hydra config
    (tmp_path / "older_ema" / "results.json").write_text(json.dumps(older_ema))
    (tmp_path / "older_ema" / ".hydra" / "config.yaml").write_text("train:\n  ema_decay: 0.99\n  monitor: val_acc\n")
    collect(tmp_path, tmp_path / "out")
    with (tmp_path / "out" / "all_runs.csv").open() as fh:
        strides = {r["job"].split("/")[0]: int(r["stride"]) for r in csv.DictReader(fh)}
    assert strides == {"paper": 100, "overlap": 10, "new": 25, "capped": 100, "fresh": 10, "older_ema": 100}
    assert "100 s10/100 s10 rn" in (tmp_path / "out" / "table3.md").read_text()
    comparison = (tmp_path / "out" / "comparison.md").read_text()
    assert "light_lstm D10 (l = 100, stride 10)" in comparison
    assert ("Made on more than one kind of machine: AMD EPYC [avx2 fma]: light_lstm D10 noise; Intel Xeon "
            "[avx2 fma avx512f]: lstm D3; not recorded: light_lstm D10, svm D100.") in comparison
    assert "scored on evenly spaced windows of each class only (eval_windows_per_class): svm D100 (5 a class)" \
        in comparison
    assert "fresh noise draw every batch (data.train_noise=resample; val/test keep the fixed draw): " \
        "light_lstm D10 noise." in comparison
    assert "Scored with Polyak-averaged weights (train.ema_decay): light_lstm D10 noise (0.999), lstm D3 (0.99)." \
        in comparison
    assert "Early-stopped and kept at the most accurate validation epoch (train.monitor=val_acc): " \
        "light_lstm D10 noise, lstm D3." in comparison
    assert "clipped to a global norm (train.clip_norm): light_lstm D10 noise (1.0)." in comparison
    assert "decoupled weight decay (AdamW, train.weight_decay): light_lstm D10 noise (0.05)." in comparison
    assert "random offset from the stride grid, redrawn every step (data.train_jitter): " \
        "light_lstm D10 noise (0-9 samples)." in comparison


def test_collect_names_validation_ties(tmp_path, capsys):
    """Two runs of one cell with the same validation accuracy: the table shows the first by
    job path, and the note names both with their test accuracies."""
    from auvjax.collect import collect

    for job, length, test in (("a_l100", 100, 0.991), ("b_l200", 200, 0.987), ("c_worse", 100, 0.999)):
        val = 0.95 if job == "c_worse" else 0.993
        res = {"experiment": "ten_classes", "num_classes": 10, "series_length": length, "noise_std": 0.0,
               "stride": length, "models": {"light_lstm": {"train_acc": 1.0, "val_acc": val, "test_acc": test}}}
        (tmp_path / job).mkdir()
        (tmp_path / job / "results.json").write_text(json.dumps(res))
    # a damaged file and another tool's results.json are skipped with a warning, not a traceback
    for job, text in (("d_damaged", "{bad"), ("e_other_tool", '{"accuracy": 0.5}')):
        (tmp_path / job).mkdir()
        (tmp_path / job / "results.json").write_text(text)
    collect(tmp_path, tmp_path / "out")
    err = capsys.readouterr().err
    assert f"skipping {tmp_path / 'd_damaged' / 'results.json'}: not readable JSON" in err
    assert f"skipping {tmp_path / 'e_other_tool' / 'results.json'}: not an auvjax.run results file" in err
    comparison = (tmp_path / "out" / "comparison.md").read_text()
    row = next(line for line in comparison.splitlines() if line.startswith("| light_lstm"))
    assert row.split(" | ")[6] == "0.991"  # D10 clean: the first of the tied jobs
    assert "Validation ties (the first job is shown): light_lstm D10 (val 0.9930: a_l100 test 0.991, " \
        "b_l200 test 0.987)." in comparison
    assert "c_worse" not in comparison


def test_collect_plots_accuracy_against_series_length_for_the_largest_class_count(tmp_path):
    """Each point is the run best on validation at its length, whatever its stride; per-sample
    methods are left out (they see one sample, whatever the window)."""
    from auvjax.collect import collect

    for job, k, length, stride, val, test, model in (
            ("d100_l100", 100, 100, 25, 0.98, 0.981, "lstm"), ("d100_l400", 100, 400, 40, 0.97, 0.99, "lstm"),
            ("d100_l400_better", 100, 400, 400, 0.985, 0.975, "lstm"), ("d10", 10, 100, 10, 0.99, 0.99, "lstm"),
            ("d100_rf", 100, 100, 100, 0.2, 0.2, "rf")):
        res = {"experiment": "x", "num_classes": k, "series_length": length, "noise_std": [0.1], "stride": stride,
               "models": {model: {"train_acc": 1.0, "val_acc": val, "test_acc": test}}}
        (tmp_path / job).mkdir()
        (tmp_path / job / "results.json").write_text(json.dumps(res))
    written = collect(tmp_path, tmp_path / "out")
    assert written["by_length"] == tmp_path / "out" / "fig_d100_test_acc_vs_series_length.png"
    assert written["by_length"].stat().st_size > 5_000
    with (tmp_path / "out" / "test_acc_vs_series_length.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["method"] for r in rows} == {"lstm"} and {r["condition"] for r in rows} == {"noise"}
    assert {(r["classes"], r["series length"]): (r["train stride"], r["test acc"], r["job"]) for r in rows} == {
        ("10", "100"): ("10", "0.99", "d10"), ("100", "100"): ("25", "0.981", "d100_l100"),
        ("100", "400"): ("400", "0.975", "d100_l400_better")}


def test_collect_keeps_runs_on_another_vehicle_out_of_the_cells_of_the_rest(tmp_path):
    """A run on another vehicle's dataset is another experiment: it gets a row of its own,
    even with the better validation score."""
    from auvjax.collect import collect

    for job, vehicle, val in (("a", "dagon", 0.95), ("b", "dagon", 0.96), ("mismatch", "dagon_asymmetric", 0.99)):
        res = {"experiment": "hundred_classes", "num_classes": 100, "series_length": 100, "noise_std": 0.0,
               "stride": 100, "models": {"residual": {"train_acc": 1.0, "val_acc": val, "test_acc": val}}}
        (tmp_path / job / ".hydra").mkdir(parents=True)
        (tmp_path / job / "results.json").write_text(json.dumps(res))
        (tmp_path / job / ".hydra" / "config.yaml").write_text(f"vehicle:\n  name: {vehicle}\n")
    collect(tmp_path, tmp_path / "out")
    rows = {line.split(" | ")[0]: line.split(" | ") for line in
            (tmp_path / "out" / "comparison.md").read_text().splitlines() if line.startswith("| residual")}
    assert rows["| residual"][8] == "0.960" and rows["| residual (dagon_asymmetric)"][8] == "0.990"

    # data simulated with other settings is another dataset too; a setting written as 1000 or
    # left at its default (an older config) is the same one
    for job, data, val in (("c", "data:\n  period_hold_s: 1000\n", 0.97),
                           ("hold", "data:\n  period_hold_s: 100.0\n", 0.995)):
        res = {"experiment": "hundred_classes", "num_classes": 100, "series_length": 100, "noise_std": 0.0,
               "stride": 100, "models": {"residual": {"train_acc": 1.0, "val_acc": val, "test_acc": val}}}
        (tmp_path / job / ".hydra").mkdir(parents=True)
        (tmp_path / job / "results.json").write_text(json.dumps(res))
        (tmp_path / job / ".hydra" / "config.yaml").write_text("vehicle:\n  name: dagon\n" + data)
    collect(tmp_path, tmp_path / "out")
    rows = {line.split(" | ")[0]: line.split(" | ") for line in
            (tmp_path / "out" / "comparison.md").read_text().splitlines() if line.startswith("| residual")}
    assert rows["| residual"][8] == "0.970" and rows["| residual (period_hold_s=100.0)"][8] == "0.995"
    assert rows["| residual (dagon_asymmetric)"][8] == "0.990"


def test_a_refused_run_keeps_the_folders_hydra_record_only_where_it_changed_nothing_else(tmp_path):
    """The entry points' :class:`~auvjax._cli.KeptRecord`: the record of a folder named by
    hydra.run.dir comes back after a refused run that left its other files as they were (its log
    aside); a run that wrote outputs there keeps its own record; sweeps are left alone."""
    from auvjax._cli import KeptRecord

    out = tmp_path / "job"
    (out / ".hydra").mkdir(parents=True)
    (out / ".hydra" / "config.yaml").write_text("data:\n  duration_s: 3000\n")
    (out / ".hydra" / "overrides.yaml").write_text("- experiment=smoke\n")
    (out / "results.json").write_text("{}")
    argv = ["experiment=smoke", "data.duration_s=-1", f"hydra.run.dir={out}"]

    kept = KeptRecord(argv)
    (out / ".hydra" / "config.yaml").write_text("data:\n  duration_s: -1\n")  # what Hydra writes first
    (out / ".hydra" / "overrides.yaml").unlink()
    (out / "run.log").write_text("auvjax: error: ...")
    kept.restore()
    assert (out / ".hydra" / "config.yaml").read_text() == "data:\n  duration_s: 3000\n"
    assert (out / ".hydra" / "overrides.yaml").read_text() == "- experiment=smoke\n"

    kept = KeptRecord(argv)
    (out / ".hydra" / "config.yaml").write_text("data:\n  duration_s: 10\n")
    (out / "checkpoints").mkdir()
    (out / "checkpoints" / "lstm.pkl").write_bytes(b"a job that started")
    kept.restore()
    assert (out / ".hydra" / "config.yaml").read_text() == "data:\n  duration_s: 10\n"

    for other in (["-m", *argv], [*argv, "distributed.enabled=true"], ["experiment=smoke"]):
        assert KeptRecord(other).files == {}


def test_collect_reads_an_older_results_file_past_a_hydra_record_no_job_ran(tmp_path, capsys):
    """An older results.json (before session 53 it left the vehicle and the data settings to
    .hydra/) beside a Hydra record that no job ran (a refused rerun's, or damaged) is collected
    with today's defaults and a warning naming it, not a traceback."""
    from auvjax.collect import main

    res = {"experiment": "smoke", "num_classes": 3, "series_length": 20, "noise_std": 0.0,
           "models": {"rf": {"train_acc": 1.0, "val_acc": 0.9, "test_acc": 0.8}}}
    records = {"refused": "data:\n  duration_s: -1\n", "unparsable": "data: [1\n", "groups": "- 1\n",
               "vehicle": "vehicle: dagon\n", "stride": "data:\n  stride: every\n"}
    for job, text in records.items():
        (tmp_path / job / ".hydra").mkdir(parents=True)
        (tmp_path / job / "results.json").write_text(json.dumps(res))
        (tmp_path / job / ".hydra" / "config.yaml").write_text(text)
    main([str(tmp_path)])
    err = capsys.readouterr().err
    for job in records:
        assert f"{tmp_path / job / 'results.json'}: its job's {job}/.hydra/config.yaml is not a config a job ran" in err
    assert "data.duration_s must be positive" in err and "its vehicle is not a mapping" in err
    with (tmp_path / "collected" / "all_runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["job"] for r in rows) == sorted(records) and {r["stride"] for r in rows} == {"20"}
    # each is the one method, rf: today's default settings for all five, none another dataset
    assert [line.split(" | ")[:3] for line in (tmp_path / "collected" / "comparison.md").read_text().splitlines()
            if line.startswith("| rf")] == [["| rf", "sample", "0.800"]]


def test_config_hash_of_the_default_training_noise_is_that_of_older_configs():
    """Committed results (from before data.train_noise, train.ema_decay, train.clip_norm,
    train.weight_decay and train.distill_weight existed) still count as completed."""
    from omegaconf import OmegaConf

    from auvjax.run import _config_hash

    cfg = compose_run()
    older = OmegaConf.create(OmegaConf.to_container(cfg))
    del older.data["train_noise"]
    del older.train["ema_decay"]
    del older.train["monitor"]
    del older.train["clip_norm"]
    del older.train["weight_decay"]
    del older.train["distill_weight"]
    assert _config_hash(cfg) == _config_hash(older)
    assert _config_hash(compose_run("data.train_noise=resample")) != _config_hash(cfg)
    assert _config_hash(compose_run("train.ema_decay=0.999")) != _config_hash(cfg)
    assert _config_hash(compose_run("train.monitor=val_acc")) != _config_hash(cfg)
    assert _config_hash(compose_run("train.clip_norm=1.0")) != _config_hash(cfg)
    assert _config_hash(compose_run("train.weight_decay=0.05")) != _config_hash(cfg)
    assert _config_hash(compose_run("train.distill_weight=0.5")) != _config_hash(cfg)


def test_config_hash_ignores_other_entry_points_and_provenance():
    from auvjax.run import _config_hash

    base = _config_hash(compose_run())
    assert _config_hash(compose_run("sysid.steps=7", "vehicle.source=elsewhere")) == base
    assert _config_hash(compose_run("data.eval_stride=null", "model=svm")) == _config_hash(compose_run("model=svm"))
    assert _config_hash(compose_run("data.eval_stride=7")) != base
    # an architecture's remat default, spelled out, is the same job; the other setting is not
    assert _config_hash(compose_run("+model.light_lstm.remat=true", "+model.lstm.remat=false")) == base
    assert _config_hash(compose_run("+model.light_lstm.remat=false")) != base


def test_committed_results_count_as_completed_under_todays_config():
    """Every committed run's recorded command line, composed with today's conf/, hashes to the
    ``config_hash`` of its results.json, so rerunning it (reproduce.sh) skips it."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from auvjax.run import NOISE_CONDITIONS, _config_hash, condition_config

    checked, composed = 0, {}  # noise=both: both conditions share one recorded command line
    with initialize_config_dir(config_dir=os.path.join(ROOT, "conf"), version_base="1.3"):
        for path in sorted(Path(ROOT, "experiments", "results").rglob("results.json")):
            results = json.loads(path.read_text())
            hydra_dir = path.parent / ".hydra"
            cond = None
            if not hydra_dir.exists() and path.parent.name in NOISE_CONDITIONS:
                hydra_dir, cond = path.parent.parent / ".hydra", path.parent.name
            if "config_hash" not in results or not hydra_dir.exists():
                continue
            overrides = tuple(o for o in OmegaConf.load(hydra_dir / "overrides.yaml") if not o.startswith("hydra."))
            if overrides not in composed:
                composed[overrides] = compose("config", overrides=list(overrides))
            cfg = composed[overrides]
            if cond is not None:  # what auvjax.run does for noise=both
                cfg = condition_config(cfg, cond)
            assert _config_hash(cfg) == results["config_hash"], path
            checked += 1
    assert checked >= 60


def test_twins_share_one_fit_and_score_as_if_fitted_apart(tmp_path, cache, caplog):
    """In one job the pooled MLP is the per-sample MLP's network, not a second training of it,
    and the pooled forest is selected from the per-sample forest's grid fits: their rows,
    histories and parameters are those of a job that fits each alone. With other settings
    for a twin (here its own learning rate, its own seed) each fits its own."""
    import pickle

    import jax
    import numpy as np

    from auvjax.errors import GateError
    from auvjax.gate import load
    from auvjax.gate.forest import Forest
    from auvjax.run import train_and_evaluate

    short = ("train.max_epochs=2", f"data.cache_dir={cache}")
    four = "model=[mlp,rf,mlp_window,rf_window]"
    dump, forests_pickled = pickle.dump, []

    def counted(obj, f, *args, **kwargs):
        if isinstance(obj, Forest):
            forests_pickled.append(os.path.relpath(f.name, tmp_path))
        return dump(obj, f, *args, **kwargs)

    proba, predicted = Forest.predict_proba, []

    def sized(self, X):
        predicted.append(len(X))
        return proba(self, X)

    with caplog.at_level("INFO", logger="auvjax"), pytest.MonkeyPatch.context() as mp:
        mp.setattr(pickle, "dump", counted)
        mp.setattr(Forest, "predict_proba", sized)
        both = train_and_evaluate(compose_run(four, *short), tmp_path / "both")
    # once, as the grid search's checkpoint; both gates hard-link that file
    assert forests_pickled == ["both/checkpoints/rf/point_0.pkl.tmp"]
    # one pass of the shared forest over the training samples scores both gates (the largest split);
    # in all, the grid point's validation pass, rf's passes over test (timed: nothing to compile),
    # train and val, and rf_window's own timed pass over test
    assert predicted.count(max(predicted)) == 1 and len(predicted) == 5
    assert all(both["models"][m]["predict_time_per_window_s"] > 0 for m in ("rf", "rf_window"))
    for first, second in (("mlp", "mlp_window"), ("rf", "rf_window")):
        assert f"training {first} (and {second}: one fit makes both)" in caplog.messages
        assert not any(m.startswith(f"training {second}") for m in caplog.messages)
    assert "mlp_window: the network trained for mlp, pooled over each window" in caplog.messages
    assert "rf_window: the grid fitted for rf, selected on window-level validation accuracy" in caplog.messages
    alone = train_and_evaluate(compose_run("model=[mlp_window,rf_window]", *short), tmp_path / "alone")
    caplog.clear()
    with caplog.at_level("INFO", logger="auvjax"):
        apart = train_and_evaluate(compose_run(four, "+model.mlp_window.learning_rate=3e-3", "+model.rf_window.seed=1",
                                               *short), tmp_path / "apart")
    assert {"training mlp", "training rf", "training mlp_window", "training rf_window"} <= set(caplog.messages)
    keys = ("train_acc", "val_acc", "test_acc", "epochs", "num_params", "per_sample", "test_confusion_matrix",
            "selected")
    for job, ref, names in ((both, alone, ("mlp_window", "rf_window")), (both, apart, ("mlp", "rf"))):
        for name in names:
            for key in keys:
                assert job["models"][name].get(key) == ref["models"][name].get(key), (name, key)
    for first, second in (("mlp", "mlp_window"), ("rf", "rf_window")):  # the one fit's cost, said so
        assert both["models"][second]["train_time_s"] == both["models"][first]["train_time_s"]
        assert not both["models"][second]["per_sample"] and both["models"][first]["per_sample"]
        assert both["models"][second]["fitted_with"] == first and "fitted_with" not in both["models"][first]
        assert "fitted_with" not in apart["models"][second]
    assert "(rf's fit) |" in (tmp_path / "both" / "results.md").read_text()
    from auvjax.collect import collect

    collect(tmp_path / "both", tmp_path / "table")
    assert ("the forest grid's fits): mlp_window (mlp's fit), rf_window (rf's fit)."
            in (tmp_path / "table" / "comparison.md").read_text())
    history = [json.loads((tmp_path / d / "history_mlp_window.json").read_text()) for d in ("both", "alone")]
    for key in ("train_loss", "val_loss", "val_acc", "lr", "best_epoch"):
        assert history[0][key] == history[1][key], key
    shared, own = (load(tmp_path / d / "gates" / "mlp_window") for d in ("both", "alone"))
    assert shared.model == "mlp_window" and shared.temporal
    for a, b in zip(*(jax.tree_util.tree_leaves(g.params) for g in (shared, own))):
        np.testing.assert_array_equal(a, b)
    windows = np.zeros((2, 5, shared.num_features))
    assert shared.as_model("mlp").predict(windows).shape == (10,)  # a label a sample
    assert shared.predict(windows).shape == (2,)
    with pytest.raises(GateError, match="cannot act as svm_window"):  # the others' fits are their own
        shared.as_model("svm_window")
    forests = [load(tmp_path / d / "gates" / "rf_window").estimator for d in ("both", "alone")]
    assert len(forests[0].estimators_) == len(forests[1].estimators_)
    for a, b in zip(*(f.estimators_ for f in forests)):  # the same trees
        for part in ("feature", "threshold", "value"):
            np.testing.assert_array_equal(getattr(a.tree_, part), getattr(b.tree_, part))
    x = np.random.default_rng(0).normal(size=(500, forests[0].n_features_in_))
    np.testing.assert_array_equal(*(f.predict_proba(x) for f in forests))
    # both selected one grid point here: one forest, one pickle under two names (hard-linked)
    assert both["models"]["rf"]["selected"] == both["models"]["rf_window"]["selected"]
    pickles = [tmp_path / "both" / "gates" / m / "estimator.pkl" for m in ("rf", "rf_window")]
    assert pickles[0].stat().st_ino == pickles[1].stat().st_ino and pickles[0].stat().st_nlink == 2
    assert pickles[0].stat().st_ino != (tmp_path / "alone" / "gates" / "rf_window" / "estimator.pkl").stat().st_ino
    np.testing.assert_array_equal(load(pickles[0].parent).estimator.predict_proba(x), forests[0].predict_proba(x))


def test_resampled_training_noise_reaches_the_neural_gates_only(tmp_path, cache, caplog):
    from auvjax.gate import load
    from auvjax.run import train_and_evaluate

    with caplog.at_level("INFO", logger="auvjax"):
        res = train_and_evaluate(compose_run("model=[light_lstm,rf]", "data.noise_std=0.05",
                                             "data.train_noise=resample", f"data.cache_dir={cache}"), tmp_path)
    assert res["train_noise"] == "resample"
    assert "training light_lstm (fresh training noise every batch)" in caplog.text
    assert "training rf" in caplog.text and "training rf (" not in caplog.text
    assert load(tmp_path / "gates" / "light_lstm").info["augment_noise_std"] == [0.05] * 9
    assert "augment_noise_std" not in load(tmp_path / "gates" / "rf").info


def test_jittered_training_windows_reach_the_lstm_gates_as_random_crops(tmp_path, cache, caplog):
    from auvjax.gate import load
    from auvjax.run import train_and_evaluate

    with caplog.at_level("INFO", logger="auvjax"):
        res = train_and_evaluate(compose_run("model=[light_lstm,rf]", "data.train_jitter=7",
                                             f"data.cache_dir={cache}"), tmp_path)
    assert res["train_jitter"] == 7
    assert "training windows jittered by 0-7 samples" in caplog.text
    lstm, rf = load(tmp_path / "gates" / "light_lstm"), load(tmp_path / "gates" / "rf")
    assert lstm.info["random_crop"] == {"length": res["series_length"], "from": res["series_length"] + 7}
    assert "random_crop" not in rf.info  # the grid windows: the first series_length samples of each
    for name in ("light_lstm", "rf"):  # scored on windows of the gate's own length
        assert 0 < res["models"][name]["train_acc"] <= 1


def test_a_mean_readout_is_recorded_and_collected_as_another_method(tmp_path, cache):
    from auvjax.collect import collect
    from auvjax.gate import load
    from auvjax.run import _config_hash, train_and_evaluate

    cfg = compose_run("model=light_lstm", "model.light_lstm.readout=mean", f"data.cache_dir={cache}")
    res = train_and_evaluate(cfg, tmp_path / "mean")
    assert res["models"]["light_lstm"]["readout"] == "mean"
    assert load(tmp_path / "mean" / "gates" / "light_lstm").model_kwargs == {"readout": "mean"}
    # the paper's readout, now in the config, leaves the hash of the runs made before it was
    assert _config_hash(compose_run("model=light_lstm", "model.light_lstm.readout=last")) == \
        _config_hash(compose_run("model=light_lstm", "~model.light_lstm.readout"))
    assert _config_hash(cfg) != _config_hash(compose_run("model=light_lstm", f"data.cache_dir={cache}"))
    collect(tmp_path, tmp_path / "out")
    with (tmp_path / "out" / "all_runs.csv").open() as fh:
        assert [r["model"] for r in csv.DictReader(fh)] == ["light_lstm (readout=mean)"]


def test_a_distilled_gate_records_its_teacher_and_is_collected_as_another_method(tmp_path, cache):
    from auvjax.collect import collect
    from auvjax.errors import ConfigError
    from auvjax.run import train_and_evaluate

    res = train_and_evaluate(compose_run("model=light_lstm", "train.distill_weight=0.5", f"data.cache_dir={cache}"),
                             tmp_path / "distilled")
    row = res["models"]["light_lstm"]
    assert row["distill_weight"] == 0.5
    teacher = row["teacher"]
    assert teacher["teacher"] == "residual" and teacher["temperature"] > 0
    # experts on the whole training block of each context: 60% of the smoke dataset's 3,000 samples
    assert teacher["fit_samples"] == 1800 and teacher["teacher_val_acc"] > 0.9
    collect(tmp_path, tmp_path / "out")
    with (tmp_path / "out" / "all_runs.csv").open() as fh:
        (collected,) = csv.DictReader(fh)
    assert collected["model"] == "light_lstm (distilled from residual, weight 0.5)"
    # the fit time is the teacher's and the network's
    assert float(collected["teacher_s"]) == pytest.approx(teacher["teacher_s"])
    assert float(collected["train_time_s"]) == pytest.approx(row["train_time_s"] + teacher["teacher_s"])
    assert "Fit time includes the distillation teacher's" in (tmp_path / "out" / "comparison.md").read_text()
    for overrides, message in ((("model=[light_lstm,mlp]",), r"\['mlp'\] selected too"),
                               (("model=light_lstm", "data.train_jitter=5"), "not with data.train_jitter")):
        with pytest.raises(ConfigError, match=message):
            train_and_evaluate(compose_run(*overrides, "train.distill_weight=0.5", f"data.cache_dir={cache}"),
                               tmp_path / "refused")


def test_an_ensemble_job_trains_its_members_by_seed_and_resumes_at_the_next_member(tmp_path, cache, caplog):
    from auvjax.collect import collect
    from auvjax.errors import ConfigError, GateError
    from auvjax.gate import load, load_ensemble
    from auvjax.run import _config_hash, train_and_evaluate

    out = tmp_path / "ensemble"
    cfg = compose_run("model=light_lstm", "model.light_lstm.members=2", f"data.cache_dir={cache}")
    row = train_and_evaluate(cfg, out)["models"]["light_lstm"]
    single = train_and_evaluate(compose_run("model=light_lstm", f"data.cache_dir={cache}"),
                                tmp_path / "single")["models"]["light_lstm"]
    assert row["members"] == 2 and [m["seed"] for m in row["member_scores"]] == [0, 1]
    # member 0 is the job's gate without members: the same seed, the same scores
    assert {k: row["member_scores"][0][k] for k in ("train_acc", "val_acc", "test_acc", "epochs")} == \
        {k: single[k] for k in ("train_acc", "val_acc", "test_acc", "epochs")}
    assert row["member_scores"][1]["val_acc"] != single["val_acc"] or \
        row["member_scores"][1]["train_acc"] != single["train_acc"]  # another seed, another gate
    assert row["num_params"] == 2 * single["num_params"] and row["epochs"] == 2 * single["epochs"]
    assert row["train_time_s"] == pytest.approx(sum(m["train_time_s"] for m in row["member_scores"]))
    ensemble = load_ensemble(out / "gates" / "light_lstm")
    assert len(ensemble.gates) == 2 and ensemble.num_params == row["num_params"]
    with pytest.raises(GateError, match="load_ensemble"):
        load(out / "gates" / "light_lstm")
    for k in (0, 1):
        assert json.loads((out / f"history_light_lstm_member{k}.json").read_text())["settings"]["seed"] == k
    # the members' settings of one, the default, leave the hash of the runs made before the key
    assert _config_hash(compose_run("model=light_lstm", "model.light_lstm.members=1")) == \
        _config_hash(compose_run("model=light_lstm", "~model.light_lstm.members"))

    # as if the job had been killed while training member 1: member 0 saved, nothing else
    first = json.loads((out / "results.json").read_text())
    (out / "results.json").write_text(json.dumps(dict(first, complete=False, models={})))
    for gone in ("gates/light_lstm/member_1", "checkpoints/light_lstm/member_1"):
        shutil.rmtree(out / gone)
    (out / "gates" / "light_lstm" / "ensemble.json").unlink()
    caplog.clear()
    with caplog.at_level("INFO", logger="auvjax"):
        resumed = train_and_evaluate(cfg, out)["models"]["light_lstm"]
    assert "reusing light_lstm member 0 (seed 0)" in caplog.text
    assert "training light_lstm member 2 of 2 (seed 1)" in caplog.text and "member 1 of 2" not in caplog.text
    def scores(r):  # all but the (measured) training times
        return {k: r[k] for k in ("train_acc", "val_acc", "test_acc")}, \
            [{k: v for k, v in m.items() if k != "train_time_s"} for m in r["member_scores"]]

    assert scores(resumed) == scores(row)

    collect(out, tmp_path / "out")
    with (tmp_path / "out" / "all_runs.csv").open() as fh:
        assert [r["model"] for r in csv.DictReader(fh)] == ["light_lstm (ensemble of 2)"]
    for overrides, message in ((("model=rf_window", "++model.rf_window.members=2"), "not of rf_window"),
                               (("model=light_lstm", "model.light_lstm.members=0"), "an integer >= 1")):
        with pytest.raises(ConfigError, match=message):
            train_and_evaluate(compose_run(*overrides, f"data.cache_dir={cache}"), tmp_path / "refused")


@pytest.mark.parametrize("override,message", [
    ("model=transformer", "transformer"),  # Hydra's own composition error
    ("data.noise_std=-1", "noise_std must be >= 0"),  # ours: one line, exit code 2
])
def test_bad_config_is_rejected_with_a_clear_message(tmp_path, override, message):
    r = run(["auvjax.run", "experiment=smoke", override, f"hydra.run.dir={tmp_path}",
             f"data.cache_dir={tmp_path / 'c'}"])
    assert r.returncode != 0
    assert message in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("overrides,message", [
    (("data.features=[u,v,zz]",), "no column 'zz' in a dataset of vehicle 'dagon'"),
    (("model=light_lstm", "model.light_lstm.members=0"), "an integer >= 1"),
    # a model's options, checked for every selected model before the data and the first gate
    # (session 52; before it, at that model's turn, after the simulation and the models before it)
    (("model=[light_lstm,rf]", "+model.rf.foo=1"), r"model.rf: unknown options for rf: \['foo'\]"),
    (("model=[rf,svm]", "model.svm.grid.C=[-1.0]"),
     r"model.svm: svm grid point \{'C': -1.0, 'gamma': 'scale'\}: The 'C' parameter of SVC must be"),
    (("model=rf", "model.rf.grid.n_estimators=7"), "model.rf: rf grid .*each entry must be a non-empty list"),
    (("model=rf", "model.rf.grid=abc"), "model.rf: rf grid must map each option to a list of values, got 'abc'"),
    (("model=[rf,light_lstm]", "+model.light_lstm.hidden=[0]"), r"model.light_lstm: hidden = \[0\]"),
    (("model=light_lstm", "+model.light_lstm.foo=1"), r"model.light_lstm: unknown options \['foo'\]"),
    (("model=light_lstm", "+model.light_lstm.learning_rate=-1"), "model.light_lstm: .*learning_rate must be positive"),
    (("model=minirocket", "model.minirocket.n_kernels=0"), "model.minirocket: n_kernels must be an integer >= 1"),
    (("model=residual", "model.residual.ridge=-1"), "model.residual: ridge must be >= 0"),
])
def test_options_that_would_fail_after_the_simulation_are_refused_before_it(tmp_path, overrides, message):
    from auvjax.errors import ConfigError
    from auvjax.run import train_and_evaluate

    with pytest.raises(ConfigError, match=message):
        train_and_evaluate(compose_run(*overrides, f"data.cache_dir={tmp_path / 'cache'}"), tmp_path / "out")
    assert not (tmp_path / "cache").exists()  # no dataset was made


@pytest.mark.parametrize("override,message", [
    ("data.series_length=5000", "longer than the shortest split"),
    ("data.duration_s=-10", "duration_s must be positive"),
    ("data.sample_rate_hz=0", "sample_rate_hz must be positive"),
    ("train.batch_size=0", "batch_size must be >= 1"),
    ("data.train_noise=fresh", "train_noise must be one of"),
    ("data.train_jitter=-1", "train_jitter must be >= 0"),
    ("data.train_jitter=100000", "series_length \\+ train_jitter = "),
    ("data.num_contexts=1", r"num_classes must be in \[2, data.num_contexts = 1\]"),  # was sklearn's traceback
    ("num_classes=12", r"num_classes must be in \[2, data.num_contexts = "),
    # each was a traceback, or (skip_completed) taken as true (session 55)
    ("num_classes=ten", "Value 'ten' of type 'str' could not be converted to Integer"),
    ("skip_completed=maybe", "Value 'maybe' is not a valid bool"),
    ("experiment_name=[1,2]", "experiment_name"),
    ("+notes=x", "Key 'notes' not in 'RunSchema'"),
    ("data.noise_std=nan", "noise_std must be >= 0"),  # (NaN passed before session 55)
    ("data.noise_condition_std=[0.01,0.01,0.02,0.01,0.01,-0.02,0.2,0.2,0.2]", "noise_condition_std must be >= 0"),
])
def test_bad_config_values_raise_config_errors(tmp_path, cache, override, message):
    """The job's checks, in process (the CLI turns a ConfigError into one line, above)."""
    from auvjax.errors import ConfigError
    from auvjax.run import train_and_evaluate

    with pytest.raises(ConfigError, match=message):
        train_and_evaluate(compose_run(override, f"data.cache_dir={cache}"), tmp_path / "out")
    assert not (tmp_path / "out" / "results.json").exists()


def test_noise_both_with_another_number_of_stds_than_features_stops_before_the_clean_condition(tmp_path):
    r = run(["auvjax.run", "experiment=smoke", "noise=both", "data.features=[u,v,r,th1]", "model=rf",
             f"hydra.run.dir={tmp_path}", f"data.cache_dir={tmp_path / 'c'}"])
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "data.noise_condition_std has 9 entries for 4 features" in r.stderr
    assert not (tmp_path / "clean").exists() and not (tmp_path / "c").exists()  # nothing was trained or simulated


def test_a_vehicle_whose_thrusters_have_names_of_their_own_gets_a_residual_gate(vehicle, tmp_path):
    """The job passes the vehicle's thruster names to the residual gate as its command features."""
    from omegaconf import OmegaConf

    from auvjax.run import train_and_evaluate

    names = ["port", "stbd", "lateral"]
    cfg = compose_run("model=residual", f"data.features=[udot,vdot,rdot,u,v,r,{','.join(names)}]",
                      f"data.cache_dir={tmp_path / 'cache'}")
    cfg.vehicle = OmegaConf.create({**with_thruster_names(vehicle, names), "name": "named"})
    res = train_and_evaluate(cfg, tmp_path / "out")
    assert res["models"]["residual"]["test_acc"] > 0.95  # (before session 55: "needs ... th1, th2, ...")


def test_features_that_leave_out_some_thrusters_commands_are_said(vehicle, caplog):
    """The default features name th1-th3: on a vehicle with a fourth thruster, one warning line
    (none for a vertical fourth thruster: its command moves nothing in the plane)."""
    from auvjax.config import DEFAULT_FEATURES as FEATURES
    from auvjax.generate import check_features
    from auvjax.vehicle import vehicle_from_dict, vehicle_to_dict

    d = vehicle_to_dict(vehicle)
    four = vehicle_from_dict({**d, "thrusters": [*d["thrusters"], {**d["thrusters"][2], "name": "th4"}]})
    lift = {**d["thrusters"][2], "name": "th4", "position": [0.0, 0.0, 0.0], "direction": [0.0, 0.0, 1.0]}
    vertical = vehicle_from_dict({**d, "thrusters": [*d["thrusters"], lift]})
    for veh, features, said in ((four, FEATURES, True), (vehicle, FEATURES, False), (vertical, FEATURES, False),
                                (four, ["udot", "vdot", "rdot", "u", "v", "r"], False)):  # no commands: a choice
        caplog.clear()
        with caplog.at_level("WARNING", logger="auvjax"):
            check_features(features, veh)
        assert ("leaves out the commands of thrusters ['th4']" in caplog.text) == said


@pytest.mark.parametrize("entry, first_line", [
    ("run", "The main job: python -m auvjax.run experiment=ten_classes"),
    ("identify", "Identify a vehicle from logs: python -m auvjax.identify sysid.data=PATH"),
    ("generate", "Generate a multi-context dataset: python -m auvjax.generate"),
    ("monitor", "Online context detection: python -m auvjax.monitor"),
])
def test_help_says_what_the_entry_point_does_and_lists_the_experiments(entry, first_line):
    r = run([f"auvjax.{entry}", "--help"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith(first_line)  # its module docstring, without the reST markup
    assert "``" not in r.stdout and ":func:" not in r.stdout and "--hydra-help" in r.stdout
    for name in ("smoke", "ten_classes", "hundred_classes"):
        assert name in r.stdout


def test_help_into_a_pipe_closed_early_ends_without_a_traceback():
    # as `python -m auvjax.run --help | head -1`: the reader is gone before the help is written
    proc = subprocess.Popen([sys.executable, "-m", "auvjax.run", "--help"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()
    stderr = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, stderr[-2000:]  # 128 + SIGPIPE, as a shell reports it
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr[-2000:]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_cpu_training_suggests_tcmalloc_only_where_it_is_not_loaded():
    """With glibc's malloc a CPU training job suggests tcmalloc; with tcmalloc loaded it does
    not, and suggests stored gates for a Light LSTM that recomputes them. The allocator moves
    speed only: the Light LSTM recomputes its gates in the backward pass (``remat``) and the
    LSTM stores them under either."""
    from glob import glob

    script = ("from auvjax._cli import allocator_hint; from auvjax.gate.models import build_model\n"
              "print(build_model('light_lstm', 3).remat, build_model('lstm', 3).remat)\n"
              "print(allocator_hint()); print(allocator_hint(recomputed_gates=True))")

    def run(preload):
        env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
        if preload:
            env["LD_PRELOAD"] = preload
        r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        return r.stdout.strip().splitlines()

    remat, hint, hint_recomputing = run(None)  # one subprocess: each imports auvjax
    assert "glibc's malloc" in hint and "LD_PRELOAD=" in hint and hint_recomputing == hint
    assert remat == "True False"
    found = glob("/usr/lib/*/libtcmalloc_minimal.so.4")
    if found:  # CI's machine may not have it: the half above still runs there
        remat, hint, hint_recomputing = run(found[0])
        assert remat == "True False" and hint == "None"
        assert hint_recomputing.startswith("training on CPU with tcmalloc")
        assert "+model.light_lstm.remat=false" in hint_recomputing


def test_compilation_cache_keeps_compiled_programs(tmp_path):
    script = ("import sys, jax, jax.numpy as jnp\n"
              "from auvjax import enable_compilation_cache\n"
              "print(enable_compilation_cache(min_compile_time_s=0.0))\n"
              "jax.jit(lambda x: jnp.sin(x) @ x)(jnp.ones((8, 8))).block_until_ready()\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    folder = tmp_path / "xla"
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300,
                       env={**env, "AUVJAX_COMPILATION_CACHE": str(folder)})
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == str(folder) and any(folder.iterdir())  # the program was written
    off = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**env, "AUVJAX_COMPILATION_CACHE": "off"})
    assert off.returncode == 0 and off.stdout.strip() == "None"


def test_gate_ensemble_script_checks_its_members_and_combines_them(tmp_path, cache, monkeypatch, capsys):
    import runpy

    from omegaconf import OmegaConf

    from auvjax.run import train_and_evaluate

    def job(folder, *overrides):
        cfg = compose_run("model=[rf_window,mlp_window]", "data.noise_std=0.05", f"data.cache_dir={cache}",
                          *overrides)
        (tmp_path / folder / ".hydra").mkdir(parents=True)
        OmegaConf.save(cfg, tmp_path / folder / ".hydra" / "config.yaml")  # as auvjax.run records it
        return train_and_evaluate(cfg, tmp_path / folder)["models"]

    rows = job("a")
    job("b", "data.series_length=10")

    def ensemble(*args):  # the script's command line, in this process (its start-up is that of every CLI)
        script = os.path.join(ROOT, "experiments", "gate_ensemble.py")
        monkeypatch.setattr(sys, "argv", [script, *map(str, args), "--out", str(tmp_path / "out")])
        monkeypatch.syspath_prepend(os.path.dirname(script))  # as `python experiments/gate_ensemble.py` has it
        capsys.readouterr()
        try:
            runpy.run_path(script, run_name="__main__")
            code = 0
        except SystemExit as stop:  # None: success; a message: status 1, as the interpreter has it
            code = 0 if stop.code is None else stop.code if isinstance(stop.code, int) else 1
        return subprocess.CompletedProcess(sys.argv, code, *capsys.readouterr())

    r = ensemble(tmp_path / "a", tmp_path / "a", "--model", "rf_window", "mlp_window")
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((tmp_path / "out" / "ensemble.json").read_text())
    for member, name in zip(report["members"], ("rf_window", "mlp_window")):  # the rebuilt windows are the run's
        assert (member["val_acc"], member["test_acc"]) == (rows[name]["val_acc"], rows[name]["test_acc"])
    assert set(report["ensembles"]) == {"mean log-probability", "mean probability"}
    assert report["ensembles"]["mean probability"]["num_params"] is None  # a forest has no parameter count
    assert all(e["predict_time_per_window_s"] > 0 for e in [*report["members"], *report["ensembles"].values()])
    # a gate with itself: the geometric mean of identical probabilities is the gate
    r = ensemble(tmp_path / "a", tmp_path / "a", "--model", "mlp_window")
    assert r.returncode == 0, r.stderr[-3000:]
    same = json.loads((tmp_path / "out" / "ensemble.json").read_text())["ensembles"]["mean log-probability"]
    assert (same["val_acc"], same["test_acc"]) == (rows["mlp_window"]["val_acc"], rows["mlp_window"]["test_acc"])
    assert same["num_params"] == 2 * rows["mlp_window"]["num_params"]
    # gates scored on other windows are refused, before any work
    r = ensemble(tmp_path / "a", tmp_path / "b", "--model", "rf_window")
    assert r.returncode == 2 and "(differs in ['series_length', 'eval_stride'])" in r.stderr
