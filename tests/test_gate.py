"""Context gates: windows protocol, models, training loop, baselines and the fit/load API."""

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from auvjax.config import DataConfig
from auvjax.errors import ConfigError, GateError
from auvjax.gate import fit, load
from auvjax.gate.models import build_model, count_params
from auvjax.generate import build_dataset
from auvjax.windows import add_noise, make_splits, spread_windows

from .conftest import ROOT
from .toys import toy


@pytest.mark.parametrize("name,classes,shape,expected", [
    ("lstm", 3, (1, 10, 9), 662_531), ("light_lstm", 3, (1, 10, 9), 17_155), ("mlp", 10, (1, 9), 201_098)])
def test_parameter_counts_match_the_paper(name, classes, shape, expected):
    import jax

    model = build_model(name, classes)
    # the shapes alone (eval_shape: nothing is computed or compiled); the smoke test counts
    # the parameters of a trained LSTM
    params = jax.eval_shape(model.init, jax.random.key(0), np.zeros(shape, np.float32))["params"]
    assert count_params(params) == expected


def test_mean_readout_heads_the_window_mean_of_the_top_hidden_states_with_the_same_parameters():
    """readout="mean": the head reads the mean over the window of the top LSTM's hidden states.
    With no hidden dense layer the head is affine, so its logits are the window mean of the
    per-step head's; the parameter tree (and the paper's count) is the last-state gate's."""
    import jax

    x = np.random.default_rng(0).normal(size=(3, 11, 9)).astype(np.float32)
    mean, steps = (build_model("light_lstm", 4, dense=(), **kw) for kw in ({"readout": "mean"}, {"per_step": True}))
    params = mean.init(jax.random.key(0), x)["params"]
    np.testing.assert_allclose(mean.apply({"params": params}, x),
                               steps.apply({"params": params}, x).mean(axis=1), rtol=1e-5, atol=1e-6)
    last = build_model("light_lstm", 3)
    shapes = jax.eval_shape(build_model("light_lstm", 3, readout="mean").init, jax.random.key(0), x)
    assert count_params(shapes["params"]) == 17_155
    assert jax.tree.structure(shapes) == jax.tree.structure(jax.eval_shape(last.init, jax.random.key(0), x))


def test_lstm_parameters_do_not_depend_on_the_window_length():
    """``init_input`` (what ``train_network`` and ``load`` initialise on) is one time step for the
    recurrent models: the same key gives the same parameters as a whole window."""
    import jax

    model = build_model("light_lstm", 3, hidden=(4,), dense=())
    key = jax.random.key(7)
    one, whole = (jax.jit(model.init)(key, np.zeros((1, n, 9), np.float32))["params"] for n in (1, 13))
    assert jax.tree.structure(one) == jax.tree.structure(whole)
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(whole)):
        np.testing.assert_array_equal(a, b)


_RECOMPUTE_CHECK = textwrap.dedent("""
    import json, jax, numpy as np, optax
    from auvjax.gate.models import build_model
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, 20, 9)).astype(np.float32)
    y = rng.integers(0, 5, 64)
    stored, recomputed = (build_model("light_lstm", 5, remat=r) for r in (False, True))
    params = jax.jit(stored.init)(jax.random.key(0), x[:1, :1])["params"]
    shapes = jax.eval_shape(recomputed.init, jax.random.key(0), x[:1, :1])["params"]
    def value_and_grad(model):
        def loss(p):
            logits = model.apply({"params": p}, x, train=True, rngs={"dropout": jax.random.key(1)})
            return optax.softmax_cross_entropy_with_integer_labels(logits, y).mean()
        return jax.jit(jax.value_and_grad(loss))(params)
    (l0, g0), (l1, g1) = value_and_grad(stored), value_and_grad(recomputed)
    pairs = zip(jax.tree.leaves(g0), jax.tree.leaves(g1))
    print(json.dumps({"same_tree": jax.tree.structure(shapes) == jax.tree.structure(params),
                      "same_loss": float(l0) == float(l1),
                      "grad_diff": max(float(np.abs(a - b).max()) for a, b in pairs),
                      "grad_max": max(float(np.abs(a).max()) for a in jax.tree.leaves(g0))}))
""")


def test_recomputed_lstm_cells_train_with_the_same_gradients_bit_for_bit():
    """``remat`` (the Light LSTM's default since session 46) recomputes the cells' gates in the
    backward pass: the parameter tree, the loss and every gradient are those of the
    stored-gates network, exactly, at the batch sizes of the committed runs' devices (64, 128),
    so those runs reproduce and their gates load and resume unchanged. Checked in a process at
    the XLA level the jobs compile at (the suite's level 0 rounds the two programs apart, by
    <= 3e-8 in a gradient; at the default level batches of 24 and 32 windows sum the first
    layer's bias gradients in another order, <= 2e-9 apart: README, "Gate training throughput")."""
    import os
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "backend_optimization_level" not in f)
    res = subprocess.run([sys.executable, "-c", _RECOMPUTE_CHECK], capture_output=True, text=True, check=True,
                         env={**os.environ, "XLA_FLAGS": flags})
    r = json.loads(res.stdout.splitlines()[-1])
    assert r["same_tree"] and r["same_loss"] and r["grad_max"] > 0, r
    assert r["grad_diff"] == 0.0, r


@pytest.fixture(scope="module")
def small_ds(vehicle):
    return build_dataset(DataConfig(num_contexts=3, duration_s=1500.0), vehicle, progress=False)


def test_dropout_draws_flax_masks_and_whole_batch_masks_under_shard_map():
    """One device: the same mask as flax's nn.Dropout (committed results stay reproducible).
    A batch split over a shard_map axis: each shard gets its rows of the whole-batch mask."""
    import flax.linen as nn
    import jax
    from jax.sharding import Mesh, PartitionSpec as P

    from auvjax.gate.models import Dropout

    x = jax.numpy.asarray(np.random.default_rng(0).normal(size=(8, 6)), jax.numpy.float32)
    key = {"dropout": jax.random.key(3)}
    ours = Dropout(0.5).apply({}, x, rngs=key)
    np.testing.assert_array_equal(ours, nn.Dropout(0.5, deterministic=False).apply({}, x, rngs=key))
    assert 0 < int((ours == 0).sum()) < x.size
    mesh = Mesh(np.asarray(jax.devices()[:1]), ("data",))
    sharded = jax.shard_map(lambda v: Dropout(0.5, batch_axis="data").apply({}, v, rngs=key), mesh=mesh,
                            in_specs=P("data"), out_specs=P("data"), check_vma=False)(x)
    np.testing.assert_array_equal(sharded, ours)


def test_splits_are_consecutive_per_class_and_never_straddle(small_ds):
    s = make_splits(small_ds, 3, series_length=50)
    assert s["train"].X.shape == (3 * 18, 50, 9)  # 900 train samples per class / 50
    assert s["val"].X.shape == (3 * 6, 50, 9) and s["test"].X.shape == (3 * 6, 50, 9)
    # the first train window of class 1 starts at t = 0 and the first val window at 60%
    u = small_ds.column("u")
    np.testing.assert_array_equal(s["train"].X[18, :, 3], u[1, :50])
    np.testing.assert_array_equal(s["val"].X[6, :, 3], u[1, 900:950])
    np.testing.assert_array_equal(s["test"].y, np.repeat([0, 1, 2], 6))
    strided = make_splits(small_ds, 3, series_length=50, stride=25)
    assert strided["train"].X.shape[0] == 3 * 35
    assert strided["test"].X.shape[0] == 3 * 11
    # overlapping training windows, the paper's non-overlapping val/test windows
    mixed = make_splits(small_ds, 3, series_length=50, stride=25, eval_stride=50)
    np.testing.assert_array_equal(mixed["train"].X, strided["train"].X)
    np.testing.assert_array_equal(mixed["test"].X, s["test"].X)
    np.testing.assert_array_equal(mixed["val"].y, s["val"].y)
    with pytest.raises(ConfigError, match="longer than the shortest split"):
        make_splits(small_ds, 3, series_length=400)


def test_jittered_training_windows_are_longer_on_the_same_grid(small_ds):
    plain = make_splits(small_ds, 3, series_length=50, stride=25)
    jit = make_splits(small_ds, 3, series_length=50, stride=25, train_jitter=24, noise_std=0.01, clean_train=True)
    noisy = make_splits(small_ds, 3, series_length=50, stride=25, noise_std=0.01)
    # 900 train samples a class: starts 0, 25, ..., 825 (34 windows of 74, the grid's last one dropped)
    assert jit["train"].X.shape == (3 * 34, 74, 9) and plain["train"].X.shape == (3 * 35, 50, 9)
    keep = np.concatenate([np.arange(34) + 35 * c for c in range(3)])
    np.testing.assert_array_equal(jit["train_clean"].X[:, :50], plain["train"].X[keep])
    np.testing.assert_array_equal(jit["train"].X[:, :50], noisy["train"].X[keep])
    np.testing.assert_array_equal(jit["train"].y, plain["train"].y[keep])
    for split in ("val", "test"):  # unchanged
        np.testing.assert_array_equal(jit[split].X, noisy[split].X)
    with pytest.raises(ConfigError, match="longer than the training split"):
        make_splits(small_ds, 3, series_length=50, train_jitter=851)
    with pytest.raises(ConfigError, match="train_jitter must be >= 0"):
        make_splits(small_ds, 3, series_length=50, train_jitter=-1)


def test_spread_windows_keeps_evenly_spaced_windows_of_every_class(small_ds):
    test = make_splits(small_ds, 3, series_length=50)["test"]  # 6 windows a class, in time order
    sub = spread_windows(test, 3)
    np.testing.assert_array_equal(sub.y, np.repeat([0, 1, 2], 3))
    # windows 0, 2 (2.5 rounds to even), 5 of each class: the first, the middle and the last
    for c in range(3):
        np.testing.assert_array_equal(sub.X[3 * c:3 * c + 3], test.X[6 * c + np.array([0, 2, 5])])
    assert spread_windows(test, 100).X.shape == test.X.shape  # a cap above the count keeps all
    with pytest.raises(ConfigError, match="eval_windows_per_class"):
        spread_windows(test, 0)


def test_noise_is_per_feature_in_physical_units_and_seeded(small_ds):
    x = np.zeros((2, 1000, 3))
    n = add_noise(x, [0.1, 0.0, 2.0], seed=5)
    np.testing.assert_allclose(n.std(axis=(0, 1)), [0.1, 0.0, 2.0], rtol=0.1)
    np.testing.assert_array_equal(n, add_noise(x, [0.1, 0.0, 2.0], seed=5))
    a = make_splits(small_ds, 3, series_length=50, noise_std=0.01, noise_seed=3)
    b = make_splits(small_ds, 3, series_length=50)
    assert not np.array_equal(a["test"].X, b["test"].X)
    # clean training windows for resampled training noise: val/test keep the same draw
    c = make_splits(small_ds, 3, series_length=50, noise_std=0.01, noise_seed=3, noisy_train=False)
    np.testing.assert_array_equal(c["train"].X, b["train"].X)
    for split in ("val", "test"):
        np.testing.assert_array_equal(c[split].X, a[split].X)
    # both training sets from one pass, as the resample condition uses them
    d = make_splits(small_ds, 3, series_length=50, noise_std=0.01, noise_seed=3, clean_train=True)
    np.testing.assert_array_equal(d["train"].X, a["train"].X)
    np.testing.assert_array_equal(d["train_clean"].X, b["train"].X)
    np.testing.assert_array_equal(d["train_clean"].y, d["train"].y)
    assert "train_clean" not in a
    # one draw per sample, whatever the stride: the distillation teacher's stride-l windows and
    # the overlapping windows the student trains on hold the same noisy samples
    e = make_splits(small_ds, 3, series_length=50, stride=25, noise_std=0.01, noise_seed=3)
    every_other = np.concatenate([np.arange(0, 35, 2) + 35 * c for c in range(3)])
    np.testing.assert_array_equal(e["train"].X[every_other], a["train"].X)


def test_training_noise_is_a_fresh_draw_per_step_and_the_same_under_shard_map():
    """``augment_std`` adds std · N(0, 1) from fold_in(fold_in(key, i), 1) to the batch: the
    step equals the plain step on the noisy batch, differs between steps, and a 1-device
    shard_map step draws the same noise."""
    import jax
    import optax
    from jax.sharding import Mesh

    from auvjax.gate.train import make_train_step

    model = build_model("light_lstm", 3, hidden=(4, 4), dense=(8,))
    xb = jax.numpy.asarray(np.random.default_rng(0).normal(size=(8, 5, 2)), jax.numpy.float32)
    yb = jax.numpy.asarray([0, 1, 2, 0, 1, 2, 0, 1])
    params = model.init(jax.random.key(0), xb)["params"]
    tx = optax.sgd(0.1)  # (Adam's first step is ~lr·sign(g): rounding flips it where g ~ 0)
    state, key, std = tx.init(params), jax.random.key(7), np.array([0.5, 2.0], np.float32)
    plain, noisy = make_train_step(model, tx), make_train_step(model, tx, augment_std=std)
    for i in (0, 1):
        noise = jax.random.normal(jax.random.fold_in(jax.random.fold_in(key, i), 1), xb.shape, xb.dtype)
        want = plain(params, state, xb + std * noise, yb, key, i)
        got = noisy(params, state, xb, yb, key, i)  # the same up to rounding (fused in one program)
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), got, want)
    assert not np.array_equal(noisy(params, state, xb, yb, key, 0)[2], plain(params, state, xb, yb, key, 0)[2])
    sharded = make_train_step(model, tx, Mesh(np.asarray(jax.devices()[:1]), ("data",)), augment_std=std)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6),
                 sharded(params, state, xb, yb, key, 1), noisy(params, state, xb, yb, key, 1))


def test_random_crops_are_windows_of_each_row_redrawn_every_step_and_the_same_under_shard_map():
    """``crop_length`` trains on x[i, o_i:o_i + l], o_i ~ U{0..L − l} from fold_in(fold_in(key, i), 2):
    the step equals the plain step on the cropped batch, the offsets differ between steps and
    rows, and a 1-device shard_map step crops the same rows."""
    import jax
    import optax
    from jax.sharding import Mesh

    from auvjax.gate.models import random_crop
    from auvjax.gate.train import make_train_step

    x = jax.numpy.asarray(np.random.default_rng(0).normal(size=(16, 9, 2)), jax.numpy.float32)
    key = jax.random.key(7)
    crops = np.asarray(random_crop(key, x, 5))
    offsets = []
    for row, crop in zip(np.asarray(x), crops):
        hits = [o for o in range(5) if np.array_equal(row[o:o + 5], crop)]
        assert len(hits) == 1
        offsets += hits
    assert len(set(offsets)) > 2  # drawn per row
    np.testing.assert_array_equal(random_crop(key, x, 9), x)  # nothing to spare: the rows as they are
    model = build_model("light_lstm", 3, hidden=(4, 4), dense=(8,))
    yb = jax.numpy.asarray(np.arange(16) % 3)
    params = model.init(jax.random.key(0), x)["params"]
    tx = optax.sgd(0.1)
    state = tx.init(params)
    plain, cropped = make_train_step(model, tx), make_train_step(model, tx, crop_length=5)
    for i in (0, 1):
        xb = random_crop(jax.random.fold_in(jax.random.fold_in(key, i), 2), x, 5)
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6),
                     cropped(params, state, x, yb, key, i), plain(params, state, xb, yb, key, i))
    assert not np.array_equal(random_crop(jax.random.fold_in(jax.random.fold_in(key, 0), 2), x, 5),
                              random_crop(jax.random.fold_in(jax.random.fold_in(key, 1), 2), x, 5))
    sharded = make_train_step(model, tx, Mesh(np.asarray(jax.devices()[:1]), ("data",)), crop_length=5)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6),
                 sharded(params, state, x, yb, key, 1), cropped(params, state, x, yb, key, 1))


@pytest.mark.parametrize("model", ["light_lstm", "mlp", "rf", "svm", "mlp_window", "rf_window", "svm_window",
                                   "minirocket"])
def test_fit_predict_evaluate_save_load(model, tmp_path):
    X, y = toy()
    Xv, yv = toy(seed=1)
    neural = model in ("light_lstm", "mlp", "mlp_window")
    # per-sample MLPs see 20 samples a window: bigger batches, as many steps as the LSTM's; 8 epochs
    # (validation accuracy 0.91-0.92 for the MLPs then, 1.0 for the Light LSTM from the 3rd)
    kw = dict(max_epochs=8, batch_size=16 if model == "light_lstm" else 128, learning_rate=3e-3,
              progress=False) if neural else {}
    if model.startswith("svm"):
        kw = dict(grid={"C": [10.0], "gamma": ["scale"]})
    if model.startswith("rf"):
        kw = dict(grid={"n_estimators": [100], "max_depth": [None]})
    if model == "minirocket":
        pytest.importorskip("aeon")
        kw = dict(n_kernels=500)
    gate = fit(X, y, Xv, yv, model=model, **kw)
    res = gate.evaluate(Xv, yv)
    assert res["accuracy"] > 0.8, res
    assert np.asarray(res["confusion_matrix"]).shape == (3, 3) and len(res["per_class_recall"]) == 3
    window_level = model not in ("mlp", "rf", "svm")
    assert gate.temporal == window_level and res["samples"] == (len(yv) if window_level else len(yv) * 20)
    p = gate.predict_proba(Xv)
    assert p.shape == ((len(Xv), 3) if window_level else (len(Xv) * 20, 3))
    np.testing.assert_allclose(p.sum(-1), 1.0, rtol=1e-5)
    if neural:
        assert gate.num_params > 0 and len(gate.history.val_acc) >= 1
    again = load(gate.save(tmp_path / model))
    np.testing.assert_array_equal(again.predict(Xv), gate.predict(Xv))


def test_a_damaged_saved_gate_is_a_gate_error_naming_its_folder(tmp_path):
    X, y = toy(n_per_class=5)
    for model, kw in (("light_lstm", {"max_epochs": 1, "hidden": (4,), "dense": (8,), "progress": False}),
                      ("rf", {"grid": {"n_estimators": [3], "max_depth": [2]}})):
        d = fit(X, y, X, y, model=model, **kw).save(tmp_path / model)
        files = [f for f in d.rglob("*") if f.is_file() and f.name != "gate.json"]
        for f in files:  # cut in half, as a copy interrupted midway leaves them
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
        with pytest.raises(GateError, match=f"{d}: .* do(es)? not read back"):
            load(d)
    gate = fit(X, y, X, y, model="rf", grid={"n_estimators": [3], "max_depth": [2]})
    (tmp_path / "a_file").write_text("")  # a folder to save into that is a file (was FileExistsError)
    with pytest.raises(GateError, match="a_file is a file: a gate is saved into a folder"):
        gate.save(tmp_path / "a_file")


def test_a_mean_readout_gate_trains_saves_loads_and_refuses_to_stream(tmp_path):
    from auvjax.gate.streaming import streaming_gate

    X, y = toy()
    Xv, yv = toy(seed=1)
    kw = dict(model="light_lstm", max_epochs=30, batch_size=16, learning_rate=3e-3, progress=False)
    gate = fit(X, y, Xv, yv, readout="mean", **kw)
    assert gate.evaluate(Xv, yv)["accuracy"] > 0.8 and gate.model_kwargs == {"readout": "mean"}
    last = fit(X, y, Xv, yv, **{**kw, "max_epochs": 1})
    assert gate.history.settings["readout"] == "mean" and last.history.settings["readout"] == "last"
    assert gate.num_params == last.num_params
    again = load(gate.save(tmp_path / "gate"))
    np.testing.assert_array_equal(again.predict_proba(Xv), gate.predict_proba(Xv))
    with pytest.raises(GateError, match="readout='mean' classifies whole windows"):
        streaming_gate(again)
    with pytest.raises(GateError, match=r"readout = 'max'; valid: \['last', 'mean'\]"):
        fit(X, y, Xv, yv, readout="max", **kw)
    with pytest.raises(GateError, match="readout is an option of the recurrent gates"):
        fit(X, y, Xv, yv, model="mlp", readout="mean", max_epochs=1, progress=False)


def test_remat_is_a_recurrent_gate_option_that_saves_and_loads(tmp_path):
    """``remat=False`` (stored gates, faster with tcmalloc) is recorded with the gate and read
    back; it is checked as readout is."""
    X, y = toy()
    Xv, yv = toy(seed=1)
    stored = fit(X, y, Xv, yv, model="light_lstm", remat=False, max_epochs=1, batch_size=16, progress=False)
    assert stored.model_kwargs == {"remat": False} and stored.estimator.remat is False
    again = load(stored.save(tmp_path / "gate"))
    assert again.estimator.remat is False and build_model("light_lstm", 3).remat is True
    np.testing.assert_array_equal(again.predict_proba(Xv), stored.predict_proba(Xv))
    with pytest.raises(GateError, match="remat is an option of the recurrent gates"):
        fit(X, y, Xv, yv, model="mlp", remat=True, max_epochs=1, progress=False)
    with pytest.raises(GateError, match="remat = 'yes' must be true or false"):
        fit(X, y, Xv, yv, model="light_lstm", remat="yes", max_epochs=1, progress=False)


def test_a_resume_that_flips_remat_is_allowed_said_and_recorded(tmp_path, caplog):
    """Stored and recomputed gates compute the same gradients, but not bit for bit at every batch
    size: a resume may flip ``remat`` (say, after switching to tcmalloc), and says so; the history
    records the latest run's setting. A history from before the record stored its gates."""
    import orbax.checkpoint as ocp

    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2, workdir=tmp_path)
    assert fit(X, y, Xv, yv, max_epochs=1, **kw).history.settings["remat"] is True
    with caplog.at_level("WARNING", logger="auvjax"):
        stored = fit(X, y, Xv, yv, max_epochs=2, remat=False, **kw)
    assert stored.history.resumed_from == 1 and stored.history.settings["remat"] is False
    assert "with remat = True there, False here: the epochs from here on may differ in the last bits" in caplog.text
    caplog.clear()  # resumed with the setting it recorded last: nothing to say
    with caplog.at_level("WARNING", logger="auvjax"):
        assert fit(X, y, Xv, yv, max_epochs=3, remat=False, **kw).history.resumed_from == 2
    assert "remat" not in caplog.text
    # a checkpoint of sessions 35-46: no "remat" in its settings, and every run stored its gates
    mgr = ocp.CheckpointManager(tmp_path / "checkpoints", item_names=("default", "history"))
    step = mgr.latest_step()
    item = mgr.restore(step, args=ocp.args.Composite(history=ocp.args.JsonRestore()))["history"]
    mgr.close()
    del item["settings"]["remat"]
    (tmp_path / "checkpoints" / str(step) / "history" / "metadata").write_text(json.dumps(item))
    with caplog.at_level("WARNING", logger="auvjax"):
        assert fit(X, y, Xv, yv, max_epochs=4, **kw).history.settings["remat"] is True
    assert "with remat = False there, True here" in caplog.text


def test_fit_twins_selects_each_form_of_the_forest_as_its_own_search_would():
    """One pass over the forest grid: the per-sample and the pooled selection may differ, and
    each is the one fit() makes of that model alone."""
    from auvjax.gate import fit_twins

    X, y = toy(n_per_class=30, length=10)
    Xv, yv = toy(n_per_class=30, length=10, seed=1)
    grid = {"n_estimators": [10, 30], "max_depth": [2, None]}
    twins = fit_twins(X, y, Xv, yv, model="rf_window", grid=grid, n_jobs=1)
    assert set(twins) == {"rf", "rf_window"} and twins["rf"].train_time_s == twins["rf_window"].train_time_s
    for name, gate in twins.items():
        alone = fit(X, y, Xv, yv, model=name, grid=grid, n_jobs=1)
        assert gate.model == name and gate.info["best"] == alone.info["best"]
        assert gate.info["scores"] == alone.info["scores"]
        np.testing.assert_array_equal(gate.predict_proba(Xv), alone.predict_proba(Xv))
    with pytest.raises(GateError, match="'svm' has no twin"):  # its pooled form is a calibrated SVC
        fit_twins(X, y, Xv, yv, model="svm")

    # twins of one grid point are scored from one pass of their forest, as each alone would be
    from auvjax.gate import evaluate_twins, scored_in_one_pass

    one = fit_twins(X, y, Xv, yv, model="rf", grid={"n_estimators": [10], "max_depth": [3]}, n_jobs=1)
    pair = [one["rf"], one["rf_window"]]
    assert scored_in_one_pass(pair) and not scored_in_one_pass([twins["rf"], twins["rf_window"]])
    for gates in (pair, [twins["rf"], twins["rf_window"]]):
        for got, gate in zip(evaluate_twins(gates, Xv, yv), gates):
            assert got == gate.evaluate(Xv, yv)


def test_forest_probabilities_are_the_same_bits_in_every_call_and_for_any_thread_count(tmp_path):
    """scikit-learn's forest adds its trees' probabilities in the order its threads finish, so
    its last bits change from call to call; the gates' Forest sums them on a fixed-point grid in
    any order: the same bits in every call and for any n_jobs, within the grid of sklearn's mean,
    and a forest gate saved and loaded is one."""
    import copy

    from sklearn.ensemble import RandomForestClassifier

    from auvjax.gate.forest import Forest

    rng = np.random.default_rng(0)
    X = rng.normal(size=(3000, 9))
    y = (2 * X[:, 0] + rng.normal(size=3000)).astype(int) % 4
    Xv = rng.normal(size=(20_000, 9))
    forest = Forest(n_estimators=64, max_depth=6, random_state=0, n_jobs=4).fit(X, y)
    p = forest.predict_proba(Xv)
    for n_jobs in (4, 4, 4, 1, 2, -1):
        np.testing.assert_array_equal(forest.set_params(n_jobs=n_jobs).predict_proba(Xv), p)
    reference = RandomForestClassifier.predict_proba(forest, Xv)  # the same trees, sklearn's sum
    np.testing.assert_allclose(p, reference, rtol=0, atol=2.0 ** -45)
    np.testing.assert_array_equal(forest.predict(Xv), forest.classes_[p.argmax(1)])

    Xw, yw = toy(n_per_class=10, length=10)
    gate = fit(Xw, yw, Xw, yw, model="rf", grid={"n_estimators": [10], "max_depth": [4]})
    assert isinstance(gate.estimator, Forest)
    np.testing.assert_array_equal(load(gate.save(tmp_path / "rf")).predict_proba(Xw), gate.predict_proba(Xw))
    old = copy.copy(gate)  # a gate saved before Forest: scikit-learn's class in its pickle, loaded as a Forest
    old.estimator = copy.deepcopy(gate.estimator)
    old.estimator.__class__ = RandomForestClassifier
    old.save(tmp_path / "sklearn")
    assert b"auvjax.gate.forest" not in (tmp_path / "sklearn" / "estimator.pkl").read_bytes()
    loaded = load(tmp_path / "sklearn")
    assert type(loaded.estimator) is Forest
    np.testing.assert_array_equal(loaded.predict_proba(Xw), gate.predict_proba(Xw))

    # an estimator pickled or loaded before, unchanged since, is hard-linked, else pickled anew
    import os

    pickle_of = {name: tmp_path / name / "estimator.pkl"
                 for name in ("rf", "twin", "like", "again", "reloaded", "refit", "written")}
    other = copy.copy(gate)  # a twin: another gate, the very same forest
    other.save(tmp_path / "twin")
    assert os.path.samefile(pickle_of["rf"], pickle_of["twin"])
    other.save(tmp_path / "like", like=gate)  # (session 51's argument: accepted, no longer needed)
    assert os.path.samefile(pickle_of["rf"], pickle_of["like"])
    # the same fit, another estimator object: its own pickle
    fit(Xw, yw, Xw, yw, model="rf", grid={"n_estimators": [10], "max_depth": [4]}).save(tmp_path / "again")
    assert not os.path.samefile(pickle_of["rf"], pickle_of["again"])
    loaded = load(tmp_path / "again")
    loaded.save(tmp_path / "reloaded")  # loaded, then saved elsewhere: linked
    assert os.path.samefile(pickle_of["again"], pickle_of["reloaded"])
    loaded.estimator.set_params(n_jobs=1)  # changed since: pickled anew, with the change
    loaded.save(tmp_path / "refit")
    assert not os.path.samefile(pickle_of["again"], pickle_of["refit"])
    assert load(tmp_path / "refit").estimator.n_jobs == 1 and load(tmp_path / "again").estimator.n_jobs != 1
    for name in ("rf", "twin", "like"):  # no file left to link to: pickled
        shutil.rmtree(tmp_path / name)
    other.save(tmp_path / "written")
    for name in ("again", "reloaded", "refit", "written"):
        assert pickle_of[name].stat().st_nlink == (2 if name in ("again", "reloaded") else 1), name
        np.testing.assert_array_equal(load(tmp_path / name).predict_proba(Xw), gate.predict_proba(Xw))


def test_an_svm_predicts_on_threads_with_the_same_bits():
    """libsvm releases the GIL: the SVM gates predict on blocks of samples, one a thread, and get
    what one call on all samples gets, bit for bit, for the ovo vote, the decision values and
    the calibrated probabilities alike."""
    from sklearn.calibration import CalibratedClassifierCV
    from sklearn.svm import SVC

    from auvjax.gate.baselines import in_threads

    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(300, 4)), rng.integers(0, 3, 300)
    Z = rng.normal(size=(9_001, 4))
    svc = SVC(kernel="rbf", decision_function_shape="ovo", random_state=0).fit(X, y)
    calibrated = CalibratedClassifierCV(SVC(kernel="rbf", random_state=0), ensemble=False).fit(X, y)
    blocks = []

    def counted(method):
        def call(Zb):
            blocks.append(len(Zb))
            return method(Zb)
        return call

    for method in (svc.predict, svc.decision_function, calibrated.predict_proba):
        whole = method(Z)
        for n_jobs in (1, 2, 4, -1):
            blocks.clear()
            np.testing.assert_array_equal(in_threads(counted(method), Z, n_jobs), whole)
            assert sum(blocks) == len(Z) and (n_jobs != 1 or blocks == [len(Z)])
    blocks.clear()
    in_threads(counted(svc.predict), Z, 4)
    assert blocks == [2251, 2250, 2250, 2250]  # four threads, each 2,000 samples or more
    in_threads(counted(svc.predict), Z[:3_999], 4)
    assert blocks[4:] == [3_999]  # too few samples for two blocks of 2,000


def test_a_killed_grid_search_resumes_after_its_last_scored_point(tmp_path, monkeypatch, caplog):
    """With a workdir the forest's grid search keeps each scored point and the best forests so
    far: killed at its third point, it fits only the last two when run again and selects as an
    uninterrupted search does; another search's progress there is not used."""
    from auvjax.gate import fit_twins
    from auvjax.gate.forest import Forest

    X, y = toy(n_per_class=30, length=10)
    Xv, yv = toy(n_per_class=30, length=10, seed=1)
    grid = {"n_estimators": [10, 30], "max_depth": [2, None]}
    whole = fit_twins(X, y, Xv, yv, model="rf", grid=grid, n_jobs=1)
    fits, fit_forest = [], Forest.fit

    def counted(self, *args, **kwargs):
        fits.append(self.get_params()["n_estimators"])
        if kill_at == len(fits):
            raise KeyboardInterrupt
        return fit_forest(self, *args, **kwargs)
    monkeypatch.setattr(Forest, "fit", counted)
    work = tmp_path / "search"
    kill_at = 3
    with pytest.raises(KeyboardInterrupt):
        fit_twins(X, y, Xv, yv, model="rf", grid=grid, n_jobs=1, workdir=work)
    assert len(json.loads((work / "search.json").read_text())["scores"]) == 2
    fits.clear()
    kill_at = None
    with caplog.at_level("INFO", logger="auvjax"):
        resumed = fit_twins(X, y, Xv, yv, model="rf", grid=grid, n_jobs=1, workdir=work)
    assert fits == [30, 30] and f"resuming the rf grid search in {work}: 2 of 4 points scored" in caplog.messages
    for name, gate in resumed.items():
        assert gate.info["best"] == whole[name].info["best"] and gate.info["scores"] == whole[name].info["scores"]
        assert gate.info["resumed"]["points"] == 2
        np.testing.assert_array_equal(gate.predict_proba(Xv), whole[name].predict_proba(Xv))
    kept = {p.name for p in work.glob("point_*.pkl")}  # the best points' forests only
    assert kept == {f"point_{j}.pkl" for j in json.loads((work / "search.json").read_text())["best"]}
    fits.clear()
    with caplog.at_level("INFO", logger="auvjax"):
        other = fit(X, y, Xv, yv, model="rf", grid={"n_estimators": [10], "max_depth": [3]}, n_jobs=1, workdir=work)
    assert fits == [10] and other.info["best"] == {"n_estimators": 10, "max_depth": 3}
    assert f"{work} holds another grid search's progress: starting afresh" in caplog.messages
    assert "resumed" not in other.info and {p.name for p in work.glob("point_*.pkl")} == {"point_0.pkl"}
    (work / "point_0.pkl").write_bytes(b"not a pickle")  # damaged: a warning, and the search starts over
    fits.clear()
    with caplog.at_level("INFO", logger="auvjax"):
        again = fit(X, y, Xv, yv, model="rf", grid={"n_estimators": [10], "max_depth": [3]}, n_jobs=1, workdir=work)
    assert fits == [10] and "resumed" not in again.info
    assert any(m.startswith(f"the grid search's progress in {work} does not read back") for m in caplog.messages)


def test_a_gate_saved_over_another_kind_of_gate_loads_as_itself(tmp_path, monkeypatch):
    X, y = toy()
    neural = fit(X, y, X, y, model="mlp_window", max_epochs=1, progress=False)
    forest = fit(X, y, X, y, model="rf_window", grid={"n_estimators": [10], "max_depth": [None]})
    d = tmp_path / "gate"
    neural.save(d)
    forest.save(d)  # the neural gate's params folder must not outlive it
    assert not (d / "params").exists()
    np.testing.assert_array_equal(load(d).predict(X), forest.predict(X))
    neural.save(d)
    assert not (d / "estimator.pkl").exists()
    np.testing.assert_array_equal(load(d).predict(X), neural.predict(X))

    # a save killed half-way leaves no gate.json: load says so instead of reading the old gate
    import pickle

    def killed(obj, file, *args, **kwargs):  # part of the pickle written, then the kill
        file.write(pickle.dumps(obj)[:100])
        raise KeyboardInterrupt
    monkeypatch.setattr(pickle, "dump", killed)
    with pytest.raises(KeyboardInterrupt):
        forest.save(d)
    with pytest.raises(GateError, match="not a saved auvjax gate"):
        load(d)
    monkeypatch.undo()
    forest.save(d)
    whole = (d / "estimator.pkl").read_bytes()
    (d / "estimator.pkl").write_bytes(whole[: len(whole) // 2])  # truncated after its save
    with pytest.raises(GateError, match="estimator.pkl does not read back, damaged"):
        load(d)
    (d / "estimator.pkl").unlink()
    with pytest.raises(GateError, match="estimator.pkl is missing"):
        load(d)


def test_minirocket_compiles_one_kernel_ahead_of_its_fit_whatever_the_memory_layout():
    pytest.importorskip("aeon")
    from aeon.transformations.collection.convolution_based import _minirocket as aeon_minirocket

    from auvjax.gate import baselines

    X, y = toy()
    Xv, yv = toy(seed=1)
    baselines.warm_up_minirocket(X.shape[2])
    warm_up = baselines._warm_ups[True]
    c_order = fit(X, y, Xv, yv, model="minirocket", n_kernels=200)
    assert warm_up.returncode == 0  # the fit waited for the child, which compiled and exited cleanly
    f_order = fit(np.asfortranarray(X), y, np.asfortranarray(Xv), yv, model="minirocket", n_kernels=200)
    np.testing.assert_array_equal(f_order.predict(np.asfortranarray(Xv)), c_order.predict(Xv))
    # every call reached numba as the same C-contiguous float32 array type: one specialisation
    sigs = aeon_minirocket._static_transform_multi.signatures
    assert len(sigs) == 1 and sigs[0][0].layout == "C" and str(sigs[0][0].dtype) == "float32", sigs


def test_minirocket_warm_up_child_loads_numpy_and_aeon_only():
    """The warm-up child runs its file by path: none of auvjax's JAX stack is imported there."""
    from auvjax.gate import minirocket_warmup

    code = ("import runpy, sys; runpy.run_path(sys.argv[1]); "
            "print(sorted(m for m in ('auvjax', 'jax', 'flax', 'optax', 'orbax') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-P", "-c", code, minirocket_warmup.__file__], capture_output=True,
                         text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout
    X = np.asfortranarray(np.arange(24, dtype=np.float64).reshape(2, 4, 3))
    Z = minirocket_warmup.channels_first(X)  # the one layout numba sees, from the gates' (n, l, f)
    assert Z.flags.c_contiguous and Z.dtype == np.float32 and Z.shape == (2, 3, 4)
    np.testing.assert_array_equal(Z, X.transpose(0, 2, 1))


def test_pooled_gate_is_the_mean_log_probability_of_its_samples():
    from auvjax.gate import pool_log_proba

    X, y = toy()
    Xv, yv = toy(seed=1)
    per_sample = fit(X, y, Xv, yv, model="rf", grid={"n_estimators": [30], "max_depth": [6]})
    pooled = fit(X, y, Xv, yv, model="rf_window", grid={"n_estimators": [30], "max_depth": [6]})
    p = per_sample.predict_proba(Xv).reshape(len(Xv), 20, 3)  # same forest: same seed and data
    expect = np.log(np.clip(p, 1e-6, 1)).mean(1).argmax(1)
    np.testing.assert_array_equal(pooled.predict(Xv), expect)
    # pooling can only help on these windows: each sample is a noisy vote for its class
    assert pooled.evaluate(Xv, yv)["accuracy"] >= per_sample.evaluate(Xv, yv)["accuracy"]
    # a single confident zero does not veto a class the other samples agree on
    q = np.full((1, 20, 2), [0.1, 0.9])
    q[0, 0] = [1.0, 0.0]
    assert pool_log_proba(q).argmax(1)[0] == 1


def test_an_ensemble_of_gates_is_the_geometric_mean_of_their_probabilities(tmp_path):
    from auvjax.gate import Ensemble, load_ensemble

    X, y = toy()
    Xv, yv = toy(seed=1)
    grid = {"n_estimators": [10], "max_depth": [4]}
    forest = fit(X, y, Xv, yv, model="rf_window", grid=grid)
    net = fit(X, y, Xv, yv, model="mlp_window", max_epochs=3, progress=False)
    np.testing.assert_allclose(Ensemble([forest, forest]).predict_proba(Xv), forest.predict_proba(Xv), atol=1e-12)
    both = load_ensemble([forest.save(tmp_path / "rf"), net.save(tmp_path / "mlp")])
    p = both.predict_proba(Xv)
    assert p.shape == (len(Xv), 3) and np.allclose(p.sum(1), 1.0)
    expect = np.log(np.clip(forest.predict_proba(Xv), 1e-30, None)) + np.log(net.predict_proba(Xv))
    np.testing.assert_array_equal(both.predict(Xv), expect.argmax(1))
    assert both.evaluate(Xv, yv)["samples"] == len(Xv) and both.num_params is None  # a forest has no count
    # a class that one member rules out loses, however sure the other is of it
    sure = [type("Fixed", (), {"temporal": True, "num_classes": 3, "num_features": 2, "num_params": 1,
                               "predict_proba": lambda self, X, q=q: np.tile(q, (len(X), 1))})()
            for q in ([0.45, 0.55, 0.0], [0.3, 0.1, 0.6])]
    vote = Ensemble(sure)
    assert vote.predict(Xv[:1])[0] == 0 and vote.predict_proba(Xv[:1])[0, 2] < 1e-12 and vote.num_params == 2
    with pytest.raises(GateError, match="at least two gates"):
        Ensemble([forest])
    with pytest.raises(GateError, match=r"\['rf'\] label single samples"):
        Ensemble([forest, fit(X, y, Xv, yv, model="rf", grid=grid)])
    X2, y2 = toy(classes=2)
    with pytest.raises(GateError, match="must share their classes and features"):
        Ensemble([forest, fit(X2, y2, X2, y2, model="rf_window", grid=grid)])


def test_fit_ensemble_trains_members_by_seed_and_an_ensemble_saves_and_loads_whole(tmp_path):
    from auvjax.gate import fit_ensemble, load_ensemble

    X, y = toy()
    Xv, yv = toy(seed=1)
    kw = {"max_epochs": 2, "progress": False}
    ens = fit_ensemble(X, y, Xv, yv, model="mlp_window", members=2, seed=3, workdir=tmp_path / "ckpt", **kw)
    assert [g.info["train"]["seed"] for g in ens.gates] == [3, 4] and ens.model == "mlp_window"
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["member_0", "member_1"]
    # member 0 is the gate fit trains with the first seed
    np.testing.assert_array_equal(ens.gates[0].predict_proba(Xv),
                                  fit(X, y, Xv, yv, model="mlp_window", seed=3, **kw).predict_proba(Xv))
    assert ens.train_time_s == pytest.approx(sum(g.train_time_s for g in ens.gates))
    back = load_ensemble(ens.save(tmp_path / "ens"))
    np.testing.assert_array_equal(back.predict_proba(Xv), ens.predict_proba(Xv))
    # saved again where its members were loaded from, it keeps them as they are (a kill loses none)
    written = [(tmp_path / "ens" / f"member_{k}" / "gate.json").stat().st_mtime_ns for k in (0, 1)]
    (tmp_path / "ens" / "ensemble.json").unlink()
    back.save(tmp_path / "ens")
    assert [(tmp_path / "ens" / f"member_{k}" / "gate.json").stat().st_mtime_ns for k in (0, 1)] == written
    assert len(load_ensemble(tmp_path / "ens").gates) == 2
    assert back.num_params == ens.num_params == 2 * ens.gates[0].num_params
    with pytest.raises(GateError, match="holds an ensemble of gates: load it with auvjax.gate.load_ensemble"):
        load(tmp_path / "ens")
    # a gate saved over the ensemble replaces it whole, and an ensemble over a gate
    forest = fit(X, y, Xv, yv, model="rf_window", grid={"n_estimators": [10], "max_depth": [4]})
    forest.save(tmp_path / "ens")
    assert load(tmp_path / "ens").model == "rf_window" and not list((tmp_path / "ens").glob("member_*"))
    with pytest.raises(GateError, match="not a saved auvjax ensemble"):
        load_ensemble(tmp_path / "ens")
    ens.save(tmp_path / "ens")
    assert not (tmp_path / "ens" / "gate.json").exists() and len(load_ensemble(tmp_path / "ens").gates) == 2
    for bad, message in (({"members": 1}, "members >= 2"), ({"model": "rf"}, "rf_window"),
                         ({"model": "residual"}, "no seed")):
        with pytest.raises(GateError, match=message):
            fit_ensemble(X, y, Xv, yv, **{"model": "mlp_window", **bad})


def test_pooled_svm_calibrates_one_column_per_class():
    # more than 3 classes: an "ovo" decision function has K(K-1)/2 columns, which calibration
    # must not be fed (it was, once, and pooled SVM fell below chance on D10)
    rng = np.random.default_rng(0)
    K = 6
    X = np.concatenate([rng.normal(size=(30, 10, 2)) * 0.8 + [np.cos(c), np.sin(c)] for c in range(K)])
    y = np.repeat(np.arange(K), 30)
    grid = {"C": [10.0], "gamma": ["scale"]}
    per_sample = fit(X, y, X, y, model="svm", grid=grid).evaluate(X, y)["accuracy"]
    pooled = fit(X, y, X, y, model="svm_window", grid=grid)
    assert pooled.predict_proba(X).shape == (len(X), K)
    assert pooled.evaluate(X, y)["accuracy"] > max(0.8, per_sample + 0.2)


def test_bad_inputs_give_clear_errors():
    X, y = toy(n_per_class=5)
    with pytest.raises(GateError, match="shape \\(windows, length, features\\)"):
        fit(X[:, :, 0], y, X, y)
    with pytest.raises(GateError, match="labels must have shape"):
        fit(X, y[:-1], X, y)
    bad = X.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(GateError, match="NaN or inf \\(window 3, step 4, feature 1\\)"):
        fit(bad, y, X, y)
    with pytest.raises(GateError, match="classes \\[1\\] are missing"):
        fit(X[y != 1], y[y != 1], X, y)
    with pytest.raises(GateError, match="labels out of range"):
        fit(X, y, X, y + 1)
    for model in ("svm", "light_lstm"):  # one class: the SVM's own error was sklearn's traceback
        with pytest.raises(GateError, match="one class only"):
            fit(X[y == 0], y[y == 0], X[y == 0], y[y == 0], model=model)
    with pytest.raises(GateError, match="unknown model"):
        fit(X, y, X, y, model="transformer")
    with pytest.raises(GateError, match="unknown options"):
        fit(X, y, X, y, model="light_lstm", max_epoch=3)
    # architectures and training settings: each caught ahead of flax, JAX, optax or NumPy
    for model, kw, error, message in (
            ("light_lstm", {"hidden": (0,)}, GateError, r"hidden = \[0\]: layer sizes must be integers >= 1"),
            ("light_lstm", {"dense": (-3,)}, GateError, r"dense = \[-3\]"),
            ("light_lstm", {"hidden": ()}, GateError, "needs at least one LSTM layer"),
            ("mlp", {"dropout": 1.5}, GateError, r"dropout = 1.5 must be in \[0, 1\)"),
            ("mlp", {"hidden": (4,)}, GateError, "the mlp gate has no option 'hidden'"),
            ("light_lstm", {"min_delta": -1.0}, ConfigError, "train.min_delta must be >= 0"),
            ("light_lstm", {"seed": -1}, ConfigError, "train.seed must be >= 0")):
        with pytest.raises(error, match=message):
            fit(X, y, X, y, model=model, max_epochs=1, progress=False, **kw)
    # a baseline's grid: every point checked before the first fit (was scikit-learn's traceback at that point)
    for model, grid, message in (("rf", {"n_estimators": [5, 0], "max_depth": [3]}, "n_estimators' parameter"),
                                 ("svm_window", {"C": [-1.0], "gamma": ["scale"]}, "'C' parameter of SVC"),
                                 ("rf", {"n_trees": [5]}, "unexpected keyword argument 'n_trees'")):
        with pytest.raises(GateError, match=f"grid point .*{message}"):
            fit(X, y, X, y, model=model, grid=grid)
    names = ["udot", "vdot", "rdot", "u", "v", "r", "th1", "th2", "th3"]
    for model, kw, message in (("residual", {"ridge": -1.0}, "ridge must be >= 0"),
                               ("residual", {"sigma_floor": -1.0}, "sigma_floor .* must be positive"),
                               ("residual", {"fit_samples": 0}, "fit_samples must be an integer >= 1"),
                               ("minirocket", {"n_kernels": 0}, "n_kernels must be an integer >= 1")):
        with pytest.raises(GateError, match=message):  # each was accepted
            fit(X, y, X, y, model=model, **({"features": names} if model == "residual" else {}), **kw)
    gate = fit(X, y, X, y, model="rf", grid={"n_estimators": [5], "max_depth": [3]})
    with pytest.raises(GateError, match="features"):
        gate.predict(X[:, :, :1])


def test_training_is_deterministic_and_keeps_best_weights():
    X, y = toy(n_per_class=20)
    Xv, yv = toy(n_per_class=10, seed=1)
    kw = dict(model="light_lstm", max_epochs=8, batch_size=16, progress=False, seed=3)
    a, b = fit(X, y, Xv, yv, **kw), fit(X, y, Xv, yv, **kw)
    assert a.history.val_loss == b.history.val_loss
    np.testing.assert_array_equal(a.predict_proba(Xv), b.predict_proba(Xv))
    best = int(np.argmin(a.history.val_loss))
    assert a.history.best_epoch == best + 1
    h = a.history
    assert set(h.as_dict()) >= {"train_loss", "train_acc", "val_loss", "val_acc", "lr", "epoch_s"}


def test_a_repeat_training_run_reuses_the_compiled_step_and_trains_the_same_network():
    """Another seed (or another data set of the same shapes) with the same architecture and
    settings traces and compiles nothing; the memoised step trains what a freshly built one
    does; another setting (here clip_norm) builds its own step."""
    import jax

    from auvjax.gate import train

    X, y = toy(n_per_class=20)
    Xv, yv = toy(n_per_class=10, seed=1)
    kw = dict(model="light_lstm", max_epochs=3, batch_size=16, progress=False, hidden=(8, 8), dense=(16,))
    fit(X, y, Xv, yv, seed=1, **kw)
    traces = []
    listener = lambda name, secs, **_: traces.append(name) if name.startswith("/jax/core/compile") else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        reused = fit(X + 0.1, y, Xv, yv, seed=2, **kw)
        assert traces == []
        fit(X, y, Xv, yv, seed=2, clip_norm=0.5, **kw)
        assert "/jax/core/compile/jaxpr_trace_duration" in traces
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    for cache in (train._gather_step, train._optimizer, train._jitted_opt_init, train._plateau):
        cache.cache_clear()
    fresh = fit(X + 0.1, y, Xv, yv, seed=2, **kw)
    assert fresh.history.val_loss == reused.history.val_loss
    np.testing.assert_array_equal(fresh.predict_proba(Xv), reused.predict_proba(Xv))


def test_fit_with_crop_length_trains_the_lstms_on_random_crops_and_the_rest_on_the_grid_windows():
    X, y = toy(n_per_class=20, length=26)
    Xv, yv = toy(n_per_class=10, seed=1)  # windows of 20
    kw = dict(model="light_lstm", max_epochs=3, batch_size=16, progress=False, seed=3)
    a, b = fit(X, y, Xv, yv, crop_length=20, **kw), fit(X, y, Xv, yv, crop_length=20, **kw)
    assert a.history.val_loss == b.history.val_loss  # the offsets derive from the seed
    assert a.info["random_crop"] == {"length": 20, "from": 26}
    assert fit(X[:, :20], y, Xv, yv, **kw).history.val_loss != a.history.val_loss
    assert "random_crop" not in fit(X, y, Xv, yv, crop_length=26, **kw).info  # nothing to spare
    rf = dict(model="rf", grid={"n_estimators": [10], "max_depth": [4]})
    # (to rounding: the forest's threads sum their trees' votes in any order, so two identical fits differ too)
    np.testing.assert_allclose(fit(X, y, Xv, yv, crop_length=20, **rf).predict_proba(Xv),
                               fit(X[:, :20], y, Xv, yv, **rf).predict_proba(Xv), rtol=0, atol=1e-12)
    with pytest.raises(GateError, match="crop_length must be in 1..26"):
        fit(X, y, Xv, yv, crop_length=27, **kw)


def test_validation_loss_is_the_mean_cross_entropy_per_window_and_per_step():
    import optax

    from auvjax.gate.train import _metrics

    rng = np.random.default_rng(0)
    for shape in ((50,), (6, 20)):  # window labels, and per-step labels of stream training
        logits = rng.normal(size=(*shape, 4)).astype(np.float32)
        y = rng.integers(0, 4, shape)
        loss, acc = _metrics(lambda p, X: logits, None, None, y)
        assert loss == pytest.approx(float(optax.softmax_cross_entropy_with_integer_labels(logits, y).mean()),
                                     rel=1e-6)
        assert acc == float((logits.argmax(-1) == y).mean())


def test_predictions_of_any_size_share_a_few_compilations():
    """Inputs of 1-16 windows compile 5 shapes (1, 2, 4, 8, 16), not 16; a padded window's
    logits are those of the same window in a full chunk of that shape."""
    import jax

    from auvjax.gate.train import _jitted_apply, make_predict, pad_rows

    model = build_model("light_lstm", 3, hidden=(4, 8), dense=(8,))
    params = model.init(jax.random.key(0), np.zeros((1, 5, 9), np.float32))["params"]
    X = np.random.default_rng(0).normal(size=(40, 5, 9)).astype(np.float32)
    predict = make_predict(model, batch_size=16)
    apply = _jitted_apply(model)
    before = apply._cache_size()
    outs = {n: predict(params, X[:n]) for n in range(1, 17)}
    assert apply._cache_size() - before == 5
    for n, out in outs.items():
        assert out.shape == (n, 3)
        if n > 8:  # padded to the same 16 rows
            np.testing.assert_array_equal(out, outs[16][:n])
    np.testing.assert_array_equal(outs[7], outs[8][:7])
    assert predict(params, X).shape == (40, 3)  # three chunks of 16, the last padded to 16
    assert apply._cache_size() - before == 5
    assert len(pad_rows(X[:3], 40, 16)) == 16 and len(pad_rows(X[:3], 3, 16)) == 4
    np.testing.assert_array_equal(pad_rows(X[:3], 3, 16)[3], X[2])


def test_residual_regressors_of_any_size_share_a_few_compilations():
    """φ(ν, n) of 1-40 rows (and of none) compiles the padded sizes 1-64 only, and every row
    equals the unbatched features."""
    import jax

    from auvjax.dynamics import planar_features
    from auvjax.gate.residual import _features, regressors

    rng = np.random.default_rng(0)
    nu, cmd = rng.normal(size=(40, 3)), rng.normal(size=(40, 3))
    before = _features._cache_size()
    for n in range(0, 41):
        phi = regressors(nu[:n], cmd[:n], batch=32)
        assert phi.shape == (n, 24)
    assert _features._cache_size() - before <= 6  # 1, 2, 4, 8, 16 and 32 rows (chunks of 32 reuse 32)
    phi = regressors(nu.reshape(8, 5, 3), cmd.reshape(8, 5, 3), batch=16)
    expected = np.stack([np.asarray(planar_features(jax.numpy.asarray(a), jax.numpy.asarray(b)))
                         for a, b in zip(nu, cmd)])
    np.testing.assert_allclose(phi.reshape(40, 24), expected, rtol=1e-6, atol=1e-12)


def test_lr_is_reduced_on_plateau_and_training_stops_early():
    X, y = toy(n_per_class=10)
    rng = np.random.default_rng(0)
    y_random = rng.integers(0, 3, len(y))  # nothing to learn: validation stalls
    gate = fit(X, y_random, X, rng.integers(0, 3, len(y)), model="mlp", max_epochs=200, batch_size=32,
               patience=6, lr_patience=2, lr_factor=0.5, progress=False)
    h = gate.history
    assert len(h.epoch) < 200 and "early stopping" in h.stopped
    assert min(h.lr) < h.lr[0]  # reduced at least once


def test_resuming_with_more_epochs_extends_the_run(tmp_path):
    """Rerunning with a larger max_epochs continues from the checkpoint, as if run at once."""
    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2)
    short = fit(X, y, Xv, yv, max_epochs=2, workdir=tmp_path / "run", **kw)
    assert short.history.stopped == "max_epochs (2)"
    longer = fit(X, y, Xv, yv, max_epochs=4, workdir=tmp_path / "run", **kw)
    at_once = fit(X, y, Xv, yv, max_epochs=4, workdir=tmp_path / "once", **kw)
    assert longer.history.epoch == [1, 2, 3, 4] and longer.history.stopped == "max_epochs (4)"
    assert longer.history.val_loss == at_once.history.val_loss
    # the resumed run's training time includes the epochs the first run trained
    assert short.history.resumed_from == 0 and longer.history.resumed_from == 2
    assert longer.train_time_s >= sum(longer.history.epoch_s) > sum(longer.history.epoch_s[2:])


def test_resuming_with_other_training_settings_is_refused_and_older_histories_resume(tmp_path):
    """A checkpoint's history records what its epochs trained with: a resume that changes any of
    it (the learning rate, the seed, the noise augmentation, the crop...) is refused, naming the
    key; max_epochs and patience may change. Histories written before the record resume unchecked."""
    import orbax.checkpoint as ocp

    X, y = toy(n_per_class=10, length=22)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2, crop_length=20)
    first = fit(X, y, Xv, yv, max_epochs=1, workdir=tmp_path / "run", **kw)
    assert first.history.settings["learning_rate"] == 1e-3 and first.history.settings["crop_length"] == 20
    for change, message in (({"learning_rate": 2e-3}, "learning_rate = 0.001 there, 0.002 here"),
                            ({"seed": 3}, "seed = 2 there, 3 here"),
                            ({"crop_length": 21}, "crop_length = 20 there, 21 here"),
                            ({"augment_noise_std": 0.1}, "augment_std = None there"),
                            # the same parameter tree, so orbax restores it: the record must tell
                            ({"readout": "mean"}, "readout = 'last' there, 'mean' here"),
                            ({"dropout": 0.3}, "dropout = 0.5 there, 0.3 here")):
        with pytest.raises(GateError, match=message):
            fit(X, y, Xv, yv, **{**kw, "max_epochs": 2, **change}, workdir=tmp_path / "run")
    resumed = fit(X, y, Xv, yv, **{**kw, "max_epochs": 2, "patience": 50}, workdir=tmp_path / "run")
    assert resumed.history.resumed_from == 1 and len(resumed.history.epoch) == 2
    mgr = ocp.CheckpointManager(tmp_path / "run" / "checkpoints", item_names=("default", "history"))
    step = mgr.latest_step()
    item = mgr.restore(step, args=ocp.args.Composite(history=ocp.args.JsonRestore()))["history"]
    mgr.close()
    metadata = tmp_path / "run" / "checkpoints" / str(step) / "history" / "metadata"
    # a checkpoint of session 34: settings without the model's keys, which then all read out the last state
    del item["settings"]["readout"], item["settings"]["dropout"]
    metadata.write_text(json.dumps(item))
    with pytest.raises(GateError, match="readout = 'last' there, 'mean' here"):
        fit(X, y, Xv, yv, **{**kw, "max_epochs": 3, "readout": "mean"}, workdir=tmp_path / "run")
    fit(X, y, Xv, yv, **{**kw, "max_epochs": 2, "dropout": 0.3}, workdir=tmp_path / "run")  # unrecorded: unchecked
    # a checkpoint from before the record: its history item without "settings"
    del item["settings"]
    metadata.write_text(json.dumps(item))
    older = fit(X, y, Xv, yv, **{**kw, "max_epochs": 3, "learning_rate": 2e-3}, workdir=tmp_path / "run")
    assert older.history.resumed_from == 2 and older.history.settings == {}


def test_a_kill_between_the_checkpoint_and_history_json_loses_no_epoch(tmp_path):
    """The history travels inside each orbax step, so a kill after a step is committed but
    before history.json is rewritten resumes with every epoch recorded."""
    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2)
    fit(X, y, Xv, yv, max_epochs=3, workdir=tmp_path / "run", **kw)
    hist_json = tmp_path / "run" / "history.json"
    stale = json.loads(hist_json.read_text())
    for k in ("epoch", "train_loss", "train_acc", "val_loss", "val_acc", "lr", "epoch_s"):
        stale[k] = stale[k][:2]  # history.json as it was when step 3 was committed
    hist_json.write_text(json.dumps(stale))
    resumed = fit(X, y, Xv, yv, max_epochs=5, workdir=tmp_path / "run", **kw)
    at_once = fit(X, y, Xv, yv, max_epochs=5, **kw)
    assert resumed.history.epoch == [1, 2, 3, 4, 5] and resumed.history.resumed_from == 3
    assert resumed.history.val_loss == at_once.history.val_loss
    assert json.loads(hist_json.read_text())["epoch"] == [1, 2, 3, 4, 5]
    # a step without the history item (checkpoints written before it existed) resumes from history.json
    for step in (tmp_path / "run" / "checkpoints").iterdir():
        shutil.rmtree(step / "history")
    longer = fit(X, y, Xv, yv, max_epochs=6, workdir=tmp_path / "run", **kw)
    assert longer.history.epoch == [1, 2, 3, 4, 5, 6]
    assert longer.history.val_loss == fit(X, y, Xv, yv, max_epochs=6, **kw).history.val_loss


def test_params_ema_keeps_the_polyak_average_of_the_iterates():
    import jax.numpy as jnp
    import optax

    from auvjax.gate.train import params_ema

    tx = optax.chain(optax.sgd(0.1), params_ema(0.8))
    params = {"w": jnp.asarray([1.0, -2.0])}
    state = tx.init(params)
    ema = np.asarray([1.0, -2.0])  # starts at the initial weights
    for k in range(5):
        grads = {"w": params["w"] * (k + 1)}
        updates, state = tx.update(grads, state, params)
        params = optax.apply_updates(params, updates)
        np.testing.assert_allclose(updates["w"], -0.1 * grads["w"])  # passes the updates unchanged
        ema = 0.8 * ema + 0.2 * np.asarray(params["w"])
        np.testing.assert_allclose(state[1].ema["w"], ema, rtol=1e-6)


def test_training_with_ema_validates_and_returns_the_average_and_resumes(tmp_path):
    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2)
    with pytest.raises(ConfigError, match="ema_decay"):
        fit(X, y, Xv, yv, max_epochs=2, ema_decay=1.0, **kw)
    short = fit(X, y, Xv, yv, max_epochs=2, ema_decay=0.9, workdir=tmp_path / "run", **kw)
    longer = fit(X, y, Xv, yv, max_epochs=4, ema_decay=0.9, workdir=tmp_path / "run", **kw)
    at_once = fit(X, y, Xv, yv, max_epochs=4, ema_decay=0.9, workdir=tmp_path / "once", **kw)
    raw = fit(X, y, Xv, yv, max_epochs=4, workdir=tmp_path / "raw", **kw)
    assert short.history.stopped == "max_epochs (2)" and longer.history.resumed_from == 2
    with pytest.raises(GateError, match="another training setup"):  # resuming a checkpoint without the average
        fit(X, y, Xv, yv, max_epochs=5, ema_decay=0.9, workdir=tmp_path / "raw", **kw)
    assert longer.history.val_loss == at_once.history.val_loss  # the average is checkpointed
    assert at_once.history.val_loss != raw.history.val_loss
    # the kept gate is the average that scored the best validation loss
    h = at_once.history
    p = at_once.predict_proba(Xv)
    assert float(-np.log(p[np.arange(len(yv)), yv]).mean()) == pytest.approx(min(h.val_loss), rel=1e-5)
    assert h.best_epoch == int(np.argmin(h.val_loss)) + 1


def test_clip_norm_clips_the_global_gradient_norm_ahead_of_adam():
    """``train.clip_norm``: Adam sees each step's gradient scaled down to the global norm
    (when above it), and the plateau rule still finds the learning rate where it did."""
    import jax
    import jax.numpy as jnp
    import optax

    from auvjax.gate.train import TrainConfig, make_optimizer

    tx = make_optimizer(TrainConfig(learning_rate=0.01, clip_norm=0.5))
    ref = optax.adam(0.01)
    params = {"a": jnp.ones(3), "b": jnp.ones(2)}
    state, ref_state = tx.init(params), ref.init(params)
    assert float(state.hyperparams["learning_rate"]) == pytest.approx(0.01)
    for scale in (1.0, 0.01, 40.0):  # norms 13, 0.13 (left alone) and 520
        grads = {"a": scale * jnp.asarray([3.0, 4.0, 0.0]), "b": scale * jnp.asarray([0.0, 12.0])}
        factor = min(1.0, 0.5 / (13.0 * scale))
        updates, state = tx.update(grads, state, params)
        expected, ref_state = ref.update(jax.tree.map(lambda g: g * factor, grads), ref_state, params)
        for k in params:
            np.testing.assert_allclose(updates[k], expected[k], rtol=1e-5)


def test_training_with_clip_norm_is_validated_recorded_and_resumes_only_its_own_setup(tmp_path):
    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2, max_epochs=2)
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(ConfigError, match="clip_norm"):
            fit(X, y, Xv, yv, clip_norm=bad, **kw)
    raw = fit(X, y, Xv, yv, workdir=tmp_path / "raw", **kw)
    clipped = fit(X, y, Xv, yv, clip_norm=0.05, workdir=tmp_path / "clipped", **kw)
    assert clipped.history.val_loss != raw.history.val_loss
    assert clipped.info["train"]["clip_norm"] == 0.05
    with pytest.raises(GateError, match="another training setup"):  # a raw checkpoint, resumed clipped
        fit(X, y, Xv, yv, **{**kw, "max_epochs": 3}, clip_norm=0.05, workdir=tmp_path / "raw")


def test_weight_decay_is_adamw_on_the_kernels_only_and_keeps_the_plateau_learning_rate():
    """``train.weight_decay``: each update is Adam's plus ``-lr · wd · w`` on the weight
    matrices, while biases get Adam's update alone; with clipping the decay is not clipped."""
    import jax.numpy as jnp
    import optax

    from auvjax.gate.train import TrainConfig, make_optimizer

    lr, wd = 0.01, 0.5
    params = {"kernel": jnp.full((2, 3), 2.0), "bias": jnp.full(3, 2.0)}
    grads = {"kernel": jnp.full((2, 3), 100.0), "bias": jnp.full(3, 100.0)}  # global norm 245
    ref = optax.adam(lr)
    ref_updates, _ = ref.update(grads, ref.init(params), params)
    for clip in (None, 1.0):  # Adam's update does not depend on the gradient's scale
        tx = make_optimizer(TrainConfig(learning_rate=lr, weight_decay=wd, clip_norm=clip))
        state = tx.init(params)
        assert float(state.hyperparams["learning_rate"]) == pytest.approx(lr)
        updates, _ = tx.update(grads, state, params)
        np.testing.assert_allclose(updates["bias"], ref_updates["bias"], rtol=1e-4)
        np.testing.assert_allclose(updates["kernel"], ref_updates["kernel"] - lr * wd * 2.0, rtol=1e-4)
    with pytest.raises(ConfigError, match="train.weight_decay must be >= 0"):
        TrainConfig(weight_decay=-0.1).validate()


def test_training_with_weight_decay_shrinks_the_kernels_and_is_recorded(tmp_path):
    import jax

    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2, max_epochs=3)
    raw = fit(X, y, Xv, yv, **kw)
    decayed = fit(X, y, Xv, yv, weight_decay=20.0, workdir=tmp_path / "decayed", **kw)
    assert decayed.info["train"]["weight_decay"] == 20.0
    kernel_norm = [sum(float(np.square(p).sum()) for path, p in
                       jax.tree_util.tree_leaves_with_path(g.params) if "kernel" in jax.tree_util.keystr(path))
                   for g in (raw, decayed)]
    assert kernel_norm[1] < 0.9 * kernel_norm[0]
    with pytest.raises(GateError, match="another training setup"):  # a decayed checkpoint, resumed raw
        fit(X, y, Xv, yv, **{**kw, "max_epochs": 4}, workdir=tmp_path / "decayed")


def test_monitor_val_acc_keeps_the_first_most_accurate_epoch_and_stops_on_it(tmp_path):
    """``monitor="val_acc"`` (Keras's ``EarlyStopping(monitor="val_accuracy")``): the kept
    weights are those of the first epoch with the highest validation accuracy, patience
    counts epochs without a better accuracy, and the plateau rule still follows the loss."""
    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, seed=2, learning_rate=3e-3)
    with pytest.raises(ConfigError, match="train.monitor must be one of val_loss, val_acc"):
        fit(X, y, Xv, yv, max_epochs=2, monitor="accuracy", **kw)
    by_acc = fit(X, y, Xv, yv, max_epochs=30, patience=4, monitor="val_acc", workdir=tmp_path / "acc", **kw)
    by_loss = fit(X, y, Xv, yv, max_epochs=30, patience=100, **kw)
    h, ref = by_acc.history, by_loss.history
    assert h.monitor == "val_acc" and ref.monitor == "val_loss"
    n = len(h.epoch)
    assert h.val_loss == ref.val_loss[:n]  # the same iterates: only the selection differs
    best = int(np.argmax(h.val_acc)) + 1  # argmax: the first of equal accuracies
    assert h.best_epoch == best and by_acc.evaluate(Xv, yv)["accuracy"] == max(h.val_acc)
    assert h.stopped == "early stopping: no val_acc improvement for 4 epochs" and n == best + 4
    assert max(h.val_acc[best:]) <= h.val_acc[best - 1]
    # replaying the rule on recorded curves gives what the run did, from either run's history
    from auvjax.gate.train import TrainConfig, replay_early_stopping
    rule = TrainConfig(patience=4, monitor="val_acc")
    assert replay_early_stopping(h, rule) == replay_early_stopping(ref, rule) == (best, n)
    assert replay_early_stopping(ref, TrainConfig(patience=100)) == (ref.best_epoch, None)
    json_hist = json.loads((tmp_path / "acc" / "history.json").read_text())
    assert json_hist["monitor"] == "val_acc"
    # a checkpoint that early-stops on the other quantity is not resumed under this one
    with pytest.raises(GateError, match="early-stops on val_acc, this run on train.monitor=val_loss"):
        fit(X, y, Xv, yv, max_epochs=40, patience=4, workdir=tmp_path / "acc", **kw)


def test_stopping_rules_script_replays_both_rules_on_recorded_histories(tmp_path):
    import importlib.util

    from auvjax.gate.train import History

    spec = importlib.util.spec_from_file_location("stopping_rules", Path(ROOT) / "experiments" / "stopping_rules.py")
    rules = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rules)
    # loss lowest at epoch 2, accuracy highest (first of two equal) at epoch 4; 30 epochs recorded
    acc = [0.5, 0.6, 0.7, 0.9, 0.9] + [0.8] * 25
    loss = [1.0, 0.2] + [0.5] * 28
    run = tmp_path / "results" / "sweep" / "3_data.series_length=20,model=lstm"
    run.mkdir(parents=True)
    (run / "history_lstm.json").write_text(json.dumps(History(val_loss=loss, val_acc=acc, epoch=list(range(1, 31)))
                                                      .as_dict()))
    rules.main([str(tmp_path / "results"), "--out", str(tmp_path / "out")])
    (row,) = json.loads((tmp_path / "out" / "stopping_rules.json").read_text())
    assert row["run"] == "sweep/3_data.series_length=20" and row["model"] == "lstm" and row["epochs"] == 30
    assert row["val_loss"] == {"best_epoch": 2, "stop_epoch": 22, "val_acc": 0.6, "val_loss": 0.2}
    assert row["val_acc"] == {"best_epoch": 4, "stop_epoch": 24, "val_acc": 0.9, "val_loss": 0.5}
    assert "| sweep/3_data.series_length=20 | lstm | 30 | 2 (0.6000), 22 | 4 (0.9000), 24 |" in \
        (tmp_path / "out" / "stopping_rules.md").read_text()


def test_resume_after_kill_matches_uninterrupted_run(tmp_path):
    """A training process killed with SIGKILL mid-run resumes from its orbax checkpoint."""
    script = textwrap.dedent(f"""
        import sys, numpy as np
        sys.path.insert(0, {str(ROOT)!r})
        from tests.toys import toy
        from auvjax.gate import fit
        X, y = toy(n_per_class=30); Xv, yv = toy(n_per_class=10, seed=1)
        gate = fit(X, y, Xv, yv, model="light_lstm", max_epochs=12, batch_size=8, progress=False,
                   patience=100, workdir=sys.argv[1], seed=7)
        np.save(sys.argv[2], gate.predict_proba(Xv))
        """)
    path = tmp_path / "train.py"
    path.write_text(script)
    killed_dir, clean_dir = tmp_path / "killed", tmp_path / "clean"
    proc = subprocess.Popen([sys.executable, str(path), str(killed_dir), str(tmp_path / "k.npy")], cwd=ROOT)
    import time

    deadline = time.time() + 240
    while time.time() < deadline:  # kill once a few epochs are checkpointed
        hist = killed_dir / "history.json"
        if hist.exists() and len(json.loads(hist.read_text())["epoch"]) >= 3:
            break
        time.sleep(0.2)
    proc.kill()
    proc.wait()
    assert not (tmp_path / "k.npy").exists()
    done_before = len(json.loads((killed_dir / "history.json").read_text())["epoch"])
    assert 3 <= done_before < 12
    subprocess.run([sys.executable, str(path), str(killed_dir), str(tmp_path / "k.npy")], cwd=ROOT, check=True)
    # the uninterrupted run, in this process (the same seed gives the same gate in any process)
    X, y = toy(n_per_class=30)
    Xv, yv = toy(n_per_class=10, seed=1)
    clean = fit(X, y, Xv, yv, model="light_lstm", max_epochs=12, batch_size=8, progress=False, patience=100,
                workdir=clean_dir, seed=7)
    np.testing.assert_array_equal(np.load(tmp_path / "k.npy"), clean.predict_proba(Xv))
    assert json.loads((killed_dir / "history.json").read_text())["val_loss"] == \
        json.loads((clean_dir / "history.json").read_text())["val_loss"]


def test_a_resume_on_another_kind_of_machine_is_allowed_said_and_recorded(tmp_path, monkeypatch, caplog):
    import auvjax.gate.train as train_mod
    from auvjax.provenance import machine_info

    here = machine_info()
    elsewhere = dict(here, isa=["sse4_2"])  # as if the first epochs ran on a CPU without AVX
    X, y = toy(n_per_class=20)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=8, progress=False, workdir=tmp_path, seed=3)
    with monkeypatch.context() as m:
        m.setattr(train_mod, "machine_info", lambda: dict(elsewhere))
        assert fit(X, y, Xv, yv, max_epochs=2, **kw).history.machines == [elsewhere]
    with caplog.at_level("WARNING", logger="auvjax"):
        gate = fit(X, y, Xv, yv, max_epochs=3, **kw)
    assert gate.history.resumed_from == 2 and gate.history.machines == [elsewhere, here]
    assert f"trained on another kind of machine (isa: ['sse4_2'] -> {here['isa']})" in caplog.text
    assert json.loads((tmp_path / "history.json").read_text())["machines"] == [elsewhere, here]
    caplog.clear()  # resumed here again: nothing to say, nothing added
    with caplog.at_level("WARNING", logger="auvjax"):
        assert fit(X, y, Xv, yv, max_epochs=4, **kw).history.machines == [elsewhere, here]
    assert "another kind of machine" not in caplog.text


def test_distillation_targets_mix_the_labels_with_the_teacher_and_a_fitted_temperature_calibrates():
    from auvjax.gate.distill import distillation_targets, fit_temperature

    y = np.array([0, 2, 1])
    p = np.array([[0.6, 0.4, 0.0], [0.1, 0.1, 0.8], [0.5, 0.25, 0.25]])
    t = distillation_targets(y, p, 0.25, 3)
    np.testing.assert_allclose(t, 0.75 * np.eye(3)[y] + 0.25 * p, rtol=1e-6)
    assert t.dtype == np.float32 and np.allclose(t.sum(1), 1.0)
    with pytest.raises(GateError, match=r"teacher_proba must have shape \(3, 4\)"):
        distillation_targets(y, p, 0.5, 4)
    with pytest.raises(GateError, match="each row summing to 1"):
        distillation_targets(y, 2 * p, 0.5, 3)
    # labels drawn from softmax(z / 2): the fitted temperature finds the 2
    rng = np.random.default_rng(0)
    z = 3.0 * rng.normal(size=(20_000, 5))
    q = np.exp(z / 2 - (z / 2).max(1, keepdims=True))
    labels = (rng.random((len(z), 1)) > np.cumsum(q / q.sum(1, keepdims=True), 1)).sum(1)
    assert fit_temperature(z, labels) == pytest.approx(2.0, rel=0.05)
    assert fit_temperature(10 * np.eye(5)[labels], labels) == 1.0  # all right: not sharpened


def test_distillation_from_a_teacher_that_agrees_with_the_labels_trains_the_same_network(tmp_path):
    """Soft targets equal to the one-hot labels train the network the labels train; a teacher
    that spreads its mass moves it, the history records the weight, and a resume that changes
    it is refused."""
    X, y = toy(n_per_class=10)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=16, progress=False, patience=100, seed=2, max_epochs=4,
              learning_rate=3e-3)
    plain = fit(X, y, Xv, yv, **kw)
    same = fit(X, y, Xv, yv, distill_weight=0.5, teacher_proba=np.eye(3)[y], workdir=tmp_path / "run", **kw)
    np.testing.assert_allclose(same.predict_proba(Xv), plain.predict_proba(Xv), atol=1e-5)
    np.testing.assert_allclose(same.history.train_loss, plain.history.train_loss, rtol=1e-5)
    assert same.history.train_acc == plain.history.train_acc  # agreement with the targets' argmax
    assert same.history.settings["distill_weight"] == 0.5
    X2, y2 = toy()
    kw2 = {**kw, "max_epochs": 10}
    confident, flat = (fit(X2, y2, Xv, yv, **kw2).predict_proba(Xv),
                       fit(X2, y2, Xv, yv, distill_weight=1.0, teacher_proba=np.full((len(y2), 3), 1 / 3),
                           **kw2).predict_proba(Xv))
    assert confident.max(1).mean() > 0.8 and flat.max(1).mean() < 0.5
    with pytest.raises(GateError, match="distill_weight = 0.5 there, 0.0 here"):
        fit(X, y, Xv, yv, **{**kw, "max_epochs": 5}, workdir=tmp_path / "run")
    with pytest.raises(GateError, match="needs both teacher_proba and distill_weight > 0"):
        fit(X, y, Xv, yv, distill_weight=0.5, **kw)
    with pytest.raises(GateError, match="not on random crops"):
        fit(np.concatenate([X, X[:, :2]], 1), y, Xv, yv, distill_weight=0.5, teacher_proba=np.eye(3)[y],
            crop_length=20, **kw)
    with pytest.raises(GateError, match="not mlp"):
        fit(X, y, Xv, yv, **{**kw, "model": "mlp"}, distill_weight=0.5, teacher_proba=np.eye(3)[y])
    with pytest.raises(ConfigError, match=r"train.distill_weight must be in \[0, 1\]"):
        fit(X, y, Xv, yv, distill_weight=1.5, teacher_proba=np.eye(3)[y], **kw)


def test_a_gate_keeps_the_names_of_its_features(tmp_path):
    """``fit(..., feature_names=...)``: the names go with the gate, saved and loaded, both twins
    of one fit and an ensemble's members; a gate told none has None. Names of the wrong number,
    repeated or empty, a residual gate whose two lists differ, or an ensemble of gates reading
    other features are GateErrors."""
    from auvjax.gate import Ensemble, fit_twins

    X, y = toy()
    names = ["level", "sine"]
    kw = {"max_epochs": 1, "progress": False}
    g = fit(X, y, X, y, model="light_lstm", feature_names=names, **kw)
    assert g.feature_names == names and load(g.save(tmp_path / "g")).feature_names == names
    assert fit(X, y, X, y, model="rf").feature_names is None
    assert {m: t.feature_names for m, t in fit_twins(X, y, X, y, model="rf", feature_names=names).items()} == \
        {"rf": names, "rf_window": names}
    assert Ensemble([g, g]).feature_names == names
    for bad in (["level"], ["level", "level"], ["level", ""]):
        with pytest.raises(GateError, match="feature_names must name each of the 2 features once"):
            fit(X, y, X, y, model="rf", feature_names=bad)
    with pytest.raises(GateError, match="the gates of an ensemble must read the same features"):
        Ensemble([g, fit(X, y, X, y, model="light_lstm", feature_names=names[::-1], **kw)])
