"""Beyond the paper: streaming gates, switch missions and detection metrics, the
physics-residual gate, the multi-context forward model and ``python -m auvjax.monitor``."""

import json
import subprocess
import sys

import jax
import numpy as np
import pytest

from auvjax.config import DataConfig
from auvjax.contexts import context_table, stack_contexts
from auvjax.dynamics import planar_feature_weights
from auvjax.errors import ConfigError, GateError, LogError
from auvjax.gate import check_options, fit, load
from auvjax.gate.residual import fit_experts, regressors
from auvjax.gate.streaming import streaming_gate
from auvjax.generate import build_dataset
from auvjax.inputs import command, draw_excitation
from auvjax.missions import (
    Missions,
    calibrate_rule,
    declared_changes,
    detection_metrics,
    resegment,
    simulate_missions,
    votes,
)
from auvjax.multimodel import evaluate_forward_model
from auvjax.provenance import describe, machine_info
from auvjax.windows import make_splits

from .conftest import ROOT, with_thruster_names
from .toys import toy

DATA = DataConfig(num_contexts=5, duration_s=3000.0)
FEATURES = list(DATA.features)


@pytest.fixture(scope="module")
def splits(vehicle):
    ds = build_dataset(DATA, vehicle, progress=False)
    return make_splits(ds, 5, FEATURES, 50)


@pytest.fixture(scope="module")
def residual_gate(splits):
    tr, va = splits["train"], splits["val"]
    return fit(tr.X, tr.y, va.X, va.y, model="residual", features=FEATURES, fit_samples=300)


@pytest.fixture(scope="module")
def missions(vehicle):
    return simulate_missions(vehicle, DATA, num_missions=4, duration_s=600.0, switch_range_s=(200.0, 400.0))


def test_streaming_lstm_carries_its_state_and_matches_the_window_gate():
    X, y = toy()
    gate = fit(X, y, X, y, model="light_lstm", max_epochs=2, batch_size=16, progress=False)
    sg = streaming_gate(gate)
    probs = sg.run(X)
    assert probs.shape == (len(X), X.shape[1], 3)
    # after l steps from a zero state, the stream's output is the window gate's
    np.testing.assert_allclose(probs[:, -1], gate.predict_proba(X), atol=1e-5)
    # stepping one sample at a time (carried state, O(1) work per step) gives the same stream
    state = sg.init(len(X))
    for t in range(X.shape[1]):
        state, p = sg.step(state, X[:, t])
        np.testing.assert_allclose(np.asarray(p), probs[:, t], atol=1e-5)
    assert sg.step_latency_us(repeats=20)["median"] > 0
    gap = X[:2].copy()
    gap[1, 7, 0] = np.nan  # (a NaN in a recurrent state stays there for the rest of the stream)
    with pytest.raises(GateError, match=r"NaN or inf \(stream 1, step 7, feature 0\)"):
        sg.run(gap)
    with pytest.raises(GateError, match="only recurrent gates"):
        streaming_gate(fit(X, y, X, y, model="rf", grid={"n_estimators": [5], "max_depth": [3]}))


def test_an_ensemble_streams_each_members_state_and_matches_the_ensemble():
    from auvjax.gate import Ensemble

    X, y = toy()
    kw = dict(model="light_lstm", max_epochs=2, batch_size=16, progress=False)
    ens = Ensemble([fit(X, y, X, y, seed=seed, **kw) for seed in (0, 1)])
    sg = streaming_gate(ens)
    probs = sg.run(X)
    assert probs.shape == (len(X), X.shape[1], 3) and len(sg.init(2)) == 2
    # after l steps from zero states, the stream's output is the ensemble's (not a member's)
    np.testing.assert_allclose(probs[:, -1], ens.predict_proba(X), atol=1e-5)
    assert np.abs(probs[:, -1] - ens.gates[0].predict_proba(X)).max() > 1e-3
    state = sg.init(len(X))
    for t in range(X.shape[1]):
        state, p = sg.step(state, X[:, t])
        np.testing.assert_allclose(np.asarray(p), probs[:, t], atol=1e-5)
    rf = fit(X, y, X, y, model="rf_window", grid={"n_estimators": [5], "max_depth": [3]})
    with pytest.raises(GateError, match="only recurrent gates"):
        streaming_gate(Ensemble([ens.gates[0], rf]))
    with pytest.raises(GateError, match="apply to the residual gate only"):
        streaming_gate(ens, memory_s=10.0)


def test_resegmented_excitation_is_the_same_signal():
    exc = draw_excitation(0, 0, 3, 3000.0, amplitude=12.0)
    fine = resegment(exc, 1.0)
    assert fine.period.shape[0] == 3000
    for t in (0.0, 1.0, 17.0, 999.0, 1000.0, 1001.0, 2534.0):
        np.testing.assert_allclose(command(fine, t), command(exc, t), atol=1e-9)


def test_missions_switch_parameters_but_not_the_state(vehicle, missions):
    from auvjax.vehicle import to_planar

    specs = context_table(5, 3, DATA.seed)
    params = stack_contexts(to_planar(vehicle), specs)
    W = np.asarray(jax.vmap(planar_feature_weights)(params))
    X = missions.X
    nu, acc, cmd = X[..., 3:6], X[..., 0:3], X[..., 6:9]
    phi = regressors(nu, cmd)
    for m in range(len(X)):
        s, a, b = missions.switch[m], missions.before[m], missions.after[m]
        assert a == 0 and b != a and 200 <= s <= 400
        res = lambda c, sl: np.abs(acc[m, sl] - phi[m, sl] @ W[c].T).max()  # noqa: E731
        assert res(a, slice(0, s)) < 1e-9 and res(b, slice(s, None)) < 1e-9  # each leg is its context
        assert res(b, slice(0, s)) > 1e-3 and res(a, slice(s, None)) > 1e-3
        # the velocity is continuous across the switch: one step changes it like any other step
        jumps = np.abs(np.diff(nu[m], axis=0)).max(axis=0)
        assert np.all(np.abs(nu[m, s] - nu[m, s - 1]) <= jumps + 1e-12)
    assert np.abs(nu[m, s] - nu[m, s - 1]).max() < 0.2  # (sat inside the raises-block below, never run)
    with pytest.raises(ConfigError, match="num_missions must be >= 1"):  # was min() of an empty sequence
        simulate_missions(vehicle, DATA, num_missions=0, duration_s=400.0, switch_range_s=(150.0, 250.0))


def test_detection_metrics_on_known_label_streams():
    T = 100
    labels = np.zeros((2, T), int)
    labels[0, 40:] = 3              # switch at 40, seen at once
    labels[0, 10:14] = 2            # a blip shorter than k: not a switch
    labels[1, 20:30] = 1            # a false switch (10 samples of 1) and back to 0: two changes
    labels[1, 55:] = 2              # switch at 50, seen 5 samples late
    ms = Missions(X=np.zeros((2, T, 1)), t=np.arange(T, dtype=float), switch=np.array([40, 50]),
                  before=np.array([0, 0]), after=np.array([3, 2]), feature_names=["x"])
    probs = np.eye(4)[labels]
    r = detection_metrics(probs, ms, k=5)
    assert [m["delay_s"] for m in r["missions"]] == [4.0, 9.0]  # (k - 1) after the first sample
    with pytest.raises(ConfigError, match=r"probs must be \(missions, time, classes\) = \(2, 100, K\)"):
        detection_metrics(probs[:, :60], ms, k=5)  # was scored as if the streams were all there
    assert r["median_delay_s"] == 6.5 and r["missed"] == 0
    assert [m["false_switches"] for m in r["missions"]] == [0, 2]
    observed = (40 + (T - 1 - 44)) + (50 + (T - 1 - 59))
    assert r["false_switches"] == 2 and r["false_switches_per_10000s"] == pytest.approx(2 / observed * 1e4)
    assert declared_changes(labels[1], 5) == [(24, 1), (34, 0), (59, 2)]
    # a confidence floor: the false switch was unsure (p = 0.5), so its samples vote for nothing
    sure = 0.97 * np.eye(4)[labels] + 0.01
    sure[1, 20:30] = [1 / 6, 0.5, 1 / 6, 1 / 6]
    assert detection_metrics(sure, ms, k=5)["false_switches"] == 2
    r = detection_metrics(sure, ms, k=5, min_prob=0.6)
    assert r["false_switches"] == 0 and r["median_delay_s"] == 6.5 and r["min_prob"] == 0.6
    assert declared_changes(votes(sure[1], 0.6), 5) == [(59, 2)]
    cal = calibrate_rule(sure, ms, ks=[5, 12], min_probs=[0.0, 0.6])
    assert (cal["k"], cal["min_prob"], cal["met"]) == (5, 0.6, True) and len(cal["grid"]) == 4
    k12 = [g for g in cal["grid"] if g["k"] == 12]
    assert all(g["median_delay_s"] == 13.5 and g["false_switches_per_10000s"] == 0 for g in k12)
    assert calibrate_rule(sure, ms, ks=[5], min_probs=[0.0])["met"] is False
    with pytest.raises(ConfigError, match="min_prob"):
        votes(sure, 1.0)
    labels[0, 40:] = 0  # never detected
    assert detection_metrics(np.eye(4)[labels], ms, k=5)["missed"] == 1


def test_residual_gate_classifies_and_explains(vehicle, splits, residual_gate):
    te = splits["test"]
    assert residual_gate.evaluate(te.X, te.y)["accuracy"] > 0.99
    res = residual_gate.estimator.residuals(te.X)  # RMS normalised residual per context
    assert res.shape == (len(te.y), 5) and (res.argmin(1) == te.y).mean() > 0.99
    assert residual_gate.num_params == 5 * 3 * 24
    # noise: still far above chance
    noisy = make_splits(build_dataset(DATA, vehicle, progress=False), 5, FEATURES, 50,
                        noise_std=list(DATA.noise_condition_std))
    g = fit(noisy["train"].X, noisy["train"].y, noisy["val"].X, noisy["val"].y, model="residual", features=FEATURES)
    assert g.evaluate(noisy["test"].X, noisy["test"].y)["accuracy"] > 0.9
    with pytest.raises(GateError, match="needs the feature names"):
        fit(te.X, te.y, te.X, te.y, model="residual")
    with pytest.raises(GateError, match="missing"):
        fit(te.X, te.y, te.X, te.y, model="residual", features=["a"] * 9)
    # thrusters named otherwise (a vehicle's own names): the commands are said, and the experts are the same
    named = [{"th1": "port", "th2": "stbd", "th3": "lateral"}.get(f, f) for f in FEATURES]
    g = fit(splits["train"].X, splits["train"].y, splits["val"].X, splits["val"].y, model="residual",
            features=named, commands=["port", "stbd", "lateral"], fit_samples=300)
    np.testing.assert_array_equal(g.estimator.experts.W, residual_gate.estimator.experts.W)
    with pytest.raises(GateError, match="missing"):  # (the th* names of the default)
        fit(te.X, te.y, te.X, te.y, model="residual", features=named)
    with pytest.raises(GateError, match=r"commands \['aft'\] are not among the features"):
        check_options("residual", 9, features=named, commands=["port", "aft"])


def test_a_new_context_from_one_trajectory(vehicle, splits, residual_gate):
    # a sixth context the gate never saw: one trajectory of it extends the experts
    ds6 = build_dataset(DataConfig(num_contexts=6, duration_s=3000.0), vehicle, progress=False)
    X6 = ds6.features(FEATURES)
    e = residual_gate.estimator.experts
    trajectories = [X6[c, :300] for c in range(6)]
    extended = fit_experts(trajectories, FEATURES)
    np.testing.assert_allclose(extended.W[:5], e.W, rtol=1e-6, atol=1e-9)
    from auvjax.gate.residual import ResidualClassifier

    windows = X6[5, 2000:3000].reshape(-1, 50, 9)
    assert (ResidualClassifier(extended).predict_proba(windows).argmax(1) == 5).all()


def test_streaming_residual_gate_detects_switches(residual_gate, missions):
    sg = streaming_gate(residual_gate, memory_s=10.0)
    r = detection_metrics(sg.run(missions.X), missions, k=10)
    assert r["missed"] == 0 and r["median_delay_s"] <= 30.0
    assert r["false_switches"] <= 1
    with pytest.raises(GateError, match="positive"):
        streaming_gate(residual_gate, memory_s=0.0)


def test_forward_model_mixture_matches_the_oracle_and_beats_one_model(splits, residual_gate):
    te = splits["test"]
    experts = residual_gate.estimator.experts
    r = evaluate_forward_model(experts, residual_gate.predict_proba(te.X), te.X, te.y, horizon_s=30.0)
    assert r["gate_accuracy"] > 0.99
    assert r["mixture"]["nrmse_sim_mean"] <= 1.1 * r["oracle"]["nrmse_sim_mean"] + 1e-6
    assert r["single"]["nrmse_sim_mean"] > 5 * r["mixture"]["nrmse_sim_mean"]
    assert r["oracle"]["nrmse_accel_mean"] < 0.1  # experts from 300 s predict their context to a few %
    # a uniform gate (no information) mixes every context and loses to the oracle
    flat = np.full((len(te.y), 5), 0.2)
    u = evaluate_forward_model(experts, flat, te.X, te.y)
    assert u["mixture"]["nrmse_sim_mean"] > 2 * r["oracle"]["nrmse_sim_mean"]
    with pytest.raises(GateError, match="horizon"):
        evaluate_forward_model(experts, flat, te.X, te.y, horizon_s=100.0)
    # each was an IndexError from NumPy or JAX indexing
    with pytest.raises(GateError, match="horizon_s and dt must be positive"):
        evaluate_forward_model(experts, flat, te.X, te.y, horizon_s=-1.0)
    with pytest.raises(GateError, match="windows of 5 features; the experts read"):
        evaluate_forward_model(experts, flat, te.X[..., :5], te.y, horizon_s=10.0)


def run(args, timeout=600):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


# every mission set has 4 missions, as the ``missions`` fixture: one compiled simulation for all
SMALL = ["data.num_contexts=4", "data.duration_s=2000", "data.series_length=40", "train.max_epochs=2",
         "train.progress=false", "missions=4", "mission_s=400", "switch_range_s=[150,250]", "residual.fit_samples=200",
         "stream_training.missions=4", "stream_training.val_missions=4", "stream_training.mission_s=200",
         "stream_training.switch_range_s=[50,150]", "calibration.missions=4"]


def compose_monitor(*overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=f"{ROOT}/conf", version_base="1.3"):
        return compose("monitor", overrides=[*SMALL, *overrides])


def test_monitor_cli_missions_and_cached_gates(tmp_path, caplog):
    out, cache = tmp_path / "mon", tmp_path / "cache"
    r = run(["auvjax.monitor", *SMALL, f"hydra.run.dir={out}", f"data.cache_dir={cache}"])
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads((out / "monitor.json").read_text())
    assert {"median_delay_s", "p90_delay_s", "false_switches_per_10000s", "step_latency_us"} <= set(res)
    assert res["gate"] == "light_lstm_stream" and res["model"] == "light_lstm"
    assert res["machine"] == machine_info() and f"on {describe()}" in r.stdout + r.stderr
    assert set(res["gates"]) == {"light_lstm_stream", "light_lstm_windows", "residual"}
    assert res["gates"]["residual"]["missed"] == 0 and res["step_latency_us"] > 0
    # each gate's declaration rule was picked on the calibration missions (seed 1), from the grid
    rule = res["gates"]["residual"]["rule"]
    assert rule["calibrated"] and rule["calibration"]["seed"] == 1 and len(rule["calibration"]["grid"]) == 30
    assert (res["k"], res["min_prob"]) == (res["gates"]["light_lstm_stream"]["rule"]["k"],
                                           res["gates"]["light_lstm_stream"]["rule"]["min_prob"])
    assert "calibrated on 4 missions of seed 1" in r.stdout + r.stderr
    assert "(calibrated)" in (out / "monitor.md").read_text()
    assert (out / "monitor.png").stat().st_size > 10_000 and "| residual |" in (out / "monitor.md").read_text()
    cached = list(cache.glob("gate-light_lstm-*"))
    assert len(cached) == 2 and all((c / "gate.json").exists() for c in cached)
    assert not list(cache.glob("*.ckpt")) and not list(cache.glob(".gate-*"))  # no leftovers

    # a second job with the same config finds both trained gates in the cache (in process)
    from omegaconf import OmegaConf

    from auvjax.config import load_data_config
    from auvjax.monitor import monitor, prepare_gates
    from auvjax.vehicle import load_vehicle

    cfg = compose_monitor(f"data.cache_dir={cache}")
    with caplog.at_level("INFO", logger="auvjax"):
        gates = prepare_gates(cfg, load_data_config(cfg.data),
                              load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True)), 0.0)
    assert caplog.text.count("reusing cached light_lstm gate") == 2
    assert set(gates) == {"light_lstm_stream", "light_lstm_windows", "residual"}
    # residual.sigma_floor: the residual gate's experts' smallest residual std (relative to the accelerations')
    floored = prepare_gates(compose_monitor(f"data.cache_dir={cache}", "gate_training=[]", "residual.sigma_floor=0.5"),
                            load_data_config(cfg.data), load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True)),
                            0.0)["residual"]
    assert np.all(np.asarray(floored.info["sigma"]) > np.asarray(gates["residual"].info["sigma"]))

    bad = run(["auvjax.monitor", *SMALL, "k=0", f"hydra.run.dir={tmp_path / 'bad'}", f"data.cache_dir={cache}"])
    assert bad.returncode == 2 and "k must be >= 1" in bad.stderr and "Traceback" not in bad.stderr
    # the other checks, in process (the CLI turns each ConfigError into one line, as above)
    for override, message in (("calibration.seed=0", "calibration.seed must differ"),
                              ("missions=0", "missions must be >= 1")):
        with pytest.raises(ConfigError, match=message):
            monitor(compose_monitor(override, f"data.cache_dir={cache}"), tmp_path / "bad2")
    # and before the simulation: the log to replay, the kind of gate to train
    fresh = tmp_path / "fresh_cache"
    for override, error, message in ((f"log={tmp_path / 'missing.csv'}", LogError, "no such log file"),
                                      ("gate_model=svm", ConfigError, "gate_training=stream trains a recurrent"),
                                      # each was found after the gates were trained (session 55)
                                      ("mission_s=-1", ConfigError, "mission_s must be positive"),
                                      ("switch_range_s=[500,3000]", ConfigError, "< mission_s"),
                                      ("stream_training.val_missions=0", ConfigError,
                                       "stream_training.val_missions must be >= 1"),
                                      ("k=ten", ConfigError, "'ten' of type 'str' could not be converted"),
                                      ("log_sample_period_s=0", ConfigError, "log_sample_period_s must be positive"),
                                      ("residual.sigma_floor=0", ConfigError, "residual: sigma_floor"),
                                      ("+foo=1", ConfigError, "Key 'foo' not in 'MonitorSchema'")):
        with pytest.raises(error, match=message):
            monitor(compose_monitor(override, f"data.cache_dir={fresh}"), tmp_path / "bad3")
    with pytest.raises(ConfigError, match="noise_condition_std has 9 entries for 3 features"):  # (was NumPy's
        monitor(compose_monitor("noise=true", "data.features=[u,v,r]", f"data.cache_dir={fresh}"),  # traceback
                tmp_path / "bad4")                                                   # after the simulation)
    assert not fresh.exists()


def test_monitor_streams_a_saved_ensemble(tmp_path, caplog):
    """``gate=PATH`` of an ensemble (a ``members=n`` job's gates/<name>) streams it as one gate."""
    from auvjax.gate import fit_ensemble
    from auvjax.monitor import monitor
    from auvjax.vehicle import load_vehicle

    data = DataConfig(num_contexts=4, duration_s=2000.0, series_length=40)
    sp = make_splits(build_dataset(data, load_vehicle("dagon"), progress=False), 4, FEATURES, 40)
    ens = fit_ensemble(sp["train"].X, sp["train"].y, sp["val"].X, sp["val"].y, model="light_lstm", members=2,
                       max_epochs=2, batch_size=32, progress=False)
    saved = ens.save(tmp_path / "ensemble")
    with caplog.at_level("INFO", logger="auvjax"):
        res = monitor(compose_monitor(f"gate={saved}", "compare_residual=false", "calibration.missions=0",
                                      f"data.cache_dir={tmp_path / 'cache'}"), tmp_path / "out")
    assert f"streaming the saved ensemble of 2 light_lstm gates {saved}" in caplog.text
    assert res["gate"] == "light_lstm" and res["model"] == "light_lstm" and set(res["gates"]) == {"light_lstm"}
    assert res["gates"]["light_lstm"]["num_params"] == ens.num_params == 2 * ens.gates[0].num_params
    assert res["step_latency_us"] > 0 and (tmp_path / "out" / "monitor.png").exists()
    assert not (tmp_path / "cache").exists()  # nothing to train: no training data set was built
    # a wrong path, or a saved gate of fewer contexts than the missions', stops the job before any simulation
    with pytest.raises(GateError, match="not a saved auvjax gate"):
        monitor(compose_monitor(f"gate={tmp_path / 'missing'}", f"data.cache_dir={tmp_path / 'cache'}"),
                tmp_path / "out2")
    with pytest.raises(ConfigError, match="tells 4 contexts apart, the missions switch among 6"):
        monitor(compose_monitor(f"gate={saved}", "data.num_contexts=6", f"data.cache_dir={tmp_path / 'cache'}"),
                tmp_path / "out3")
    assert not (tmp_path / "cache").exists()


def test_monitor_replays_a_log_through_a_saved_gate(tmp_path, caplog):
    """A saved residual gate, streamed on a mission written as a log file."""
    from auvjax.vehicle import load_vehicle

    veh = load_vehicle("dagon")
    data = DataConfig(num_contexts=4, duration_s=2000.0, series_length=40)
    sp = make_splits(build_dataset(data, veh, progress=False), 4, FEATURES, 40)
    gate = fit(sp["train"].X, sp["train"].y, sp["val"].X, sp["val"].y, model="residual", features=FEATURES,
               fit_samples=200)
    gate.save(tmp_path / "residual_gate")
    assert load(tmp_path / "residual_gate").model == "residual"
    ms = simulate_missions(veh, data, num_missions=1, duration_s=400.0, switch_range_s=(150.0, 250.0))
    x = ms.X[0]
    csv = tmp_path / "mission.csv"
    cols = ["t", "run", "u", "v", "r", "th1", "th2", "th3", "udot", "vdot", "rdot"]
    order = [3, 4, 5, 6, 7, 8, 0, 1, 2]
    csv.write_text(",".join(cols) + "\n" + "\n".join(
        ",".join([f"{ms.t[i]:.1f}", "1", *(f"{x[i, j]:.10g}" for j in order)]) for i in range(len(x))) + "\n")
    out2 = tmp_path / "replay"
    r = run(["auvjax.monitor", *SMALL, f"gate={tmp_path / 'residual_gate'}", f"log={csv}",
             f"hydra.run.dir={out2}", f"data.cache_dir={tmp_path / 'cache'}"])
    assert r.returncode == 0, r.stderr[-3000:]
    rep = json.loads((out2 / "log_replay.json").read_text())
    assert rep["machine"] == machine_info()
    changes = rep["runs"]["1"]["residual"]["declared_changes"]
    assert changes and changes[-1]["context"] == int(ms.after[0])
    assert 0 <= changes[-1]["t_s"] - ms.switch[0] <= 30
    assert (out2 / "log_replay.png").exists()
    # a log with names of its own, no time column and no accelerations: the gates get central
    # differences of the velocities (before session 56: refused, after the gates were ready)
    from auvjax.monitor import monitor

    bare = tmp_path / "bare.csv"
    bare.write_text("trial,surge,v,r,th1,th2,th3\n" + "\n".join(
        ",".join(["1", *(f"{x[i, j]:.10g}" for j in order[:6])]) for i in range(len(x))) + "\n")
    with caplog.at_level("WARNING", logger="auvjax"):
        rep = monitor(compose_monitor(f"gate={tmp_path / 'residual_gate'}", f"log={bare}", "log_sample_period_s=1",
                                      "log_columns={run: trial, u: surge}", f"data.cache_dir={tmp_path / 'cache'}"),
                      tmp_path / "bare")
    assert "runs [1] log no accelerations: the gates get central differences" in caplog.text
    changes = rep["runs"]["1"]["residual"]["declared_changes"]
    assert changes and changes[-1]["context"] == int(ms.after[0]) and 0 <= changes[-1]["t_s"] - ms.switch[0] <= 30
    with pytest.raises(ConfigError, match=r"the gates need features \['x'\] that the log lacks"):  # (before any gate)
        monitor(compose_monitor(f"log={bare}", "log_columns={run: trial, u: surge}", "data.features=[u,x]",
                                f"data.cache_dir={tmp_path / 'fresh'}"), tmp_path / "bad_features")
    assert not (tmp_path / "fresh").exists()
    # the gate knows its features: given them in another order, one line before any mission
    swapped = ["u", "v", "r", "udot", "vdot", "rdot", "th1", "th2", "th3"]
    with pytest.raises(ConfigError, match=r"residual gate reads the features \['udot', 'vdot', 'rdot', 'u'"):
        monitor(compose_monitor(f"gate={tmp_path / 'residual_gate'}", f"data.features=[{','.join(swapped)}]",
                                f"data.cache_dir={tmp_path / 'fresh'}"), tmp_path / "swapped")
    assert not (tmp_path / "fresh").exists()
    # the same 4-context gate on missions among 6 contexts: one line, before any mission
    r = run(["auvjax.monitor", *SMALL, f"gate={tmp_path / 'residual_gate'}", "data.num_contexts=6",
             f"hydra.run.dir={tmp_path / 'six'}", f"data.cache_dir={tmp_path / 'cache'}"])
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "residual gate tells 4 contexts apart, the missions switch among 6" in r.stderr


def test_streaming_training_fine_tunes_a_window_gate(vehicle, splits):
    from auvjax.gate.streaming import train_streaming_gate
    from auvjax.gate.train import TrainConfig

    tr, va = splits["train"], splits["val"]
    window_gate = fit(tr.X, tr.y, va.X, va.y, model="light_lstm", max_epochs=1, batch_size=16, progress=False)
    tiny = TrainConfig(max_epochs=1, batch_size=4, learning_rate=1e-12, progress=False)
    kw = dict(num_missions=4, val_missions=4, mission_s=200.0, switch_range_s=(50.0, 150.0))
    tuned = train_streaming_gate(vehicle, DATA, "light_lstm", tiny, init_gate=window_gate, **kw)
    # it starts from the window gate's weights and keeps its scaler (a 1e-12 step barely moves them)
    for a, b in zip(jax.tree.leaves(tuned.params), jax.tree.leaves(window_gate.params)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    np.testing.assert_array_equal(tuned.scaler.mean, window_gate.scaler.mean)
    assert tuned.info["fine_tuned"]
    with pytest.raises(GateError, match="3-class"):
        train_streaming_gate(vehicle, DATA, "light_lstm", tiny, num_classes=5, init_gate=fit(
            *toy(), *toy(), model="light_lstm", max_epochs=1, batch_size=16, progress=False), **kw)


def test_gate_cache_key_of_default_training_settings_predates_the_newer_keys():
    """``train.ema_decay`` and ``train.monitor`` at their defaults leave the monitor's gate cache
    key what it was before they existed (this value), so gates cached then are still found;
    set, they change it."""
    from auvjax.gate.train import TrainConfig
    from auvjax.monitor import gate_cache_dir
    from auvjax.vehicle import load_vehicle

    data, vehicle = DataConfig(num_contexts=10), load_vehicle("dagon")
    key = lambda **kw: gate_cache_dir(data, vehicle, "light_lstm", TrainConfig(batch_size=128, **kw), 0.0, {}).name
    assert key() == "gate-light_lstm-e75cf739ecfb2c04"
    assert len({key(), key(ema_decay=0.999), key(monitor="val_acc")}) == 3
    jittered = gate_cache_dir(DataConfig(num_contexts=10, train_jitter=9), vehicle, "light_lstm",
                              TrainConfig(batch_size=128), 0.0, {}).name
    assert jittered != key()  # data.train_jitter=0 keeps the key above


def test_a_replayed_log_has_the_command_columns_of_the_vehicles_thrusters(vehicle, tmp_path):
    """``log=PATH`` on a vehicle whose thrusters have names of their own reads those columns;
    ``log_columns`` reads a log's own names."""
    from omegaconf import OmegaConf

    from auvjax.monitor import read_log
    from auvjax.vehicle import vehicle_from_dict

    named = vehicle_from_dict(with_thruster_names(vehicle, "abc"))
    csv = tmp_path / "log.csv"
    csv.write_text("u,v,r,c,b,a,udot,vdot,rdot\n" + "0,0,0,3,2,1,0,0,0\n" * 4)
    lg = read_log(OmegaConf.create({"log": str(csv)}), named)
    assert lg.command_columns == ("a", "b", "c")
    np.testing.assert_array_equal(lg.runs[0].cmd[0], [1, 2, 3])
    with pytest.raises(LogError, match=r"missing required column\(s\) \['th1', 'th2', 'th3'\]"):
        read_log(OmegaConf.create({"log": str(csv)}), vehicle)
    # the log's own names through log_columns; a log without a time column at log_sample_period_s
    lg = read_log(OmegaConf.create({"log": str(csv), "log_columns": {"th1": "a", "th2": "b", "th3": "c"},
                                    "log_sample_period_s": 1.0}), vehicle)
    assert lg.command_columns == ("th1", "th2", "th3") and lg.sample_period_s == 1.0
    np.testing.assert_array_equal(lg.runs[0].cmd[0], [1, 2, 3])
    # for gates of another rate: resampled to theirs (log_resample, the default), or streamed as it is
    cfg = OmegaConf.create({"log": str(csv), "log_columns": {"th1": "a", "th2": "b", "th3": "c"}})
    assert read_log(cfg, vehicle, DataConfig(sample_rate_hz=2.0)).sample_period_s == 0.5
    assert read_log(OmegaConf.merge(cfg, {"log_resample": False}), vehicle, DataConfig(sample_rate_hz=2.0)) \
        .sample_period_s == 0.25
