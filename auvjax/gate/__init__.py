"""Context gates: ``fit`` a classifier on windows, ``load`` it back.

    from auvjax.gate import fit, load
    gate = fit(X_train, y_train, X_val, y_val, model="light_lstm", max_epochs=50)
    gate.evaluate(X_test, y_test)["accuracy"]
    gate.save("my_gate"); gate = load("my_gate")

X is a float array (n, l, f) of windows in physical units and y the integer class
of each window (0..K-1, every class present in train). Models:

* ``lstm``, ``light_lstm`` — the paper's recurrent gates, one label per window;
* ``mlp``, ``svm``, ``rf`` — the paper's per-sample baselines: they classify every
  sample of the windows, so ``predict`` returns n·l labels and ``evaluate`` scores per
  sample, as in the paper;
* ``mlp_window``, ``svm_window``, ``rf_window`` — the same per-sample classifiers
  pooled over the window: the log-probabilities of its l samples are averaged and the
  argmax is the window's label (hyperparameters are chosen on window-level validation
  accuracy);
* ``minirocket`` — MiniRocket features + ridge classifier (aeon, the ``tsc`` extra),
  one label per window;
* ``residual`` — the physics-residual gate (:mod:`auvjax.gate.residual`): one
  identified planar model per context, the window goes to the model that explains
  its accelerations best. It needs the feature names (``features=``).

Inputs are standardised with statistics of the training data, stored with the gate
(the residual gate works in physical units: its scaler is the identity). Several
trained window-level gates act as one through :class:`Ensemble`: ``fit_ensemble`` trains
its members with successive seeds, ``Ensemble.save`` and ``load_ensemble`` keep it.
``fit_twins`` makes a per-sample model and its pooled form (``mlp``/``mlp_window``,
``rf``/``rf_window``) from one fit, as :func:`fit` would make each.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from auvjax.distributed import is_primary, process_local_checkpointing
from auvjax.errors import GateError
from auvjax.files import read_pickle, write_pickle_atomic, write_text_atomic
from auvjax.gate.baselines import (check_n_kernels, fit_minirocket, grid_points, grid_search, in_threads,
                                   pool_log_proba)
from auvjax.gate.distill import distillation_targets
from auvjax.gate.models import TEMPORAL, build_model, count_params, init_input
from auvjax.gate.residual import check_residual_options, fit_residual
from auvjax.gate.train import History, TrainConfig, log_softmax_np, make_predict, train_network
from auvjax.windows import Scaler

SAMPLE_MODELS = ("mlp", "svm", "rf")
POOLED = {"mlp_window": "mlp", "svm_window": "svm", "rf_window": "rf"}
MODELS = ("lstm", "light_lstm", *SAMPLE_MODELS, *POOLED, "minirocket", "residual")
NEURAL = ("lstm", "light_lstm", "mlp", "mlp_window")  # trained by the optax loop (checkpointed)
# a per-sample model and its pooled form whose fits are one (fit_twins): the MLP's network, the forest's grid
# (the pooled SVM is a calibrated SVC, another fit)
TWINS = {"mlp": "mlp_window", "mlp_window": "mlp", "rf": "rf_window", "rf_window": "rf"}
# fits that keep their progress in a workdir: the optax loop's checkpoints, the grid searches'
GRID_SEARCHED = ("svm", "rf", "svm_window", "rf_window")
CHECKPOINTED = (*NEURAL, *GRID_SEARCHED)
__all__ = ["CHECKPOINTED", "MODELS", "NEURAL", "POOLED", "SAMPLE_MODELS", "TWINS", "Ensemble", "Gate", "TrainConfig",
           "cached_gate", "check_options", "evaluate_twins", "fit", "fit_ensemble", "fit_or_load", "fit_twins",
           "geometric_mean_proba", "load", "load_ensemble", "load_saved", "pool_log_proba", "score_labels",
           "scored_in_one_pass"]
ENSEMBLE_FILE = "ensemble.json"  # marks a whole saved Ensemble, as gate.json marks a Gate


def _check_inputs(X, y=None, *, num_features=None, num_classes=None, name="X"):
    X = np.asarray(X)
    if X.ndim != 3:
        raise GateError(f"{name} must have shape (windows, length, features), got {X.shape}")
    if X.shape[0] == 0:
        raise GateError(f"{name} is empty")
    if X.dtype.kind not in "fiu":
        raise GateError(f"{name} must be numeric, got dtype {X.dtype}")
    if num_features is not None and X.shape[2] != num_features:
        raise GateError(f"{name} has {X.shape[2]} features, the gate was trained on {num_features}")
    if not np.isfinite(X).all():
        w, t, f = np.argwhere(~np.isfinite(X))[0]
        raise GateError(f"{name} contains NaN or inf (window {w}, step {t}, feature {f})")
    if y is None:
        return X.astype(np.float64), None
    y = np.asarray(y)
    if y.shape != (X.shape[0],):
        raise GateError(f"labels must have shape ({X.shape[0]},) for {X.shape[0]} windows, got {y.shape}")
    if y.dtype.kind not in "iu" and not (y.dtype.kind == "f" and np.all(y == np.round(y))):
        raise GateError(f"labels must be integers, got dtype {y.dtype}")
    y = y.astype(np.int64)
    if y.min() < 0 or (num_classes is not None and y.max() >= num_classes):
        raise GateError(f"labels out of range: {y.min()}..{y.max()}, the gate has classes 0..{num_classes - 1}"
                        if num_classes is not None else f"labels must be >= 0, got {y.min()}")
    return X.astype(np.float64), y


class Gate:
    """A trained context gate (see the module docstring)."""

    def __init__(self, model: str, num_classes: int, scaler: Scaler, estimator: Any, *,
                 params: Any = None, history: History | None = None, info: dict | None = None,
                 model_kwargs: dict | None = None, train_time_s: float = 0.0):
        self.model, self.num_classes, self.scaler = model, num_classes, scaler
        self.estimator, self.params = estimator, params
        self.history = history
        self.info = info or {}
        self.model_kwargs = model_kwargs or {}
        self.train_time_s = train_time_s
        self._predict = make_predict(estimator) if params is not None else None
        self.saved_to: Path | None = None  # the folder this gate was last saved to or loaded from

    def as_model(self, model: str) -> Gate:
        """The same trained network under the other name it goes by: an ``mlp`` gate as
        ``mlp_window`` (its sample probabilities pooled over each window), or back. Their
        training is the same (the optax loop selects the epoch on per-sample validation
        either way), so one training serves both."""
        if self.params is None or model == self.model or POOLED.get(model, model) != self.base_model:
            raise GateError(f"a {self.model} gate cannot act as {model}: only the per-sample neural network "
                            f"'mlp' and its pooled form 'mlp_window' share one training")
        return Gate(model, self.num_classes, self.scaler, self.estimator, params=self.params, history=self.history,
                    info=copy.deepcopy(self.info), model_kwargs=dict(self.model_kwargs),
                    train_time_s=self.train_time_s)

    @property
    def base_model(self) -> str:
        """The per-sample classifier a pooled model is built on (else the model itself)."""
        return POOLED.get(self.model, self.model)

    @property
    def temporal(self) -> bool:
        """True when the gate labels whole windows (recurrent, pooled or MiniRocket)."""
        return self.model not in SAMPLE_MODELS

    @property
    def num_params(self) -> int | None:
        """Trainable parameters of the neural models, the experts' weights of the residual
        gate (None for SVM, RF and MiniRocket)."""
        if self.model == "residual":
            return int(self.estimator.experts.W.size)
        return count_params(self.params) if self.params is not None else None

    @property
    def num_features(self) -> int:
        return int(self.scaler.mean.shape[0])

    @property
    def feature_names(self) -> list[str] | None:
        """The names of the features the gate reads, in order (:func:`fit`'s
        ``feature_names``, or the residual gate's ``features``); None where it was not told."""
        return self.info.get("feature_names")

    def _inputs(self, X) -> np.ndarray:
        """Standardised windows (n, l, f), flattened to (n·l, f) for per-sample classifiers."""
        X, _ = _check_inputs(X, num_features=self.num_features)
        X = self.scaler(X)
        return X.reshape(-1, X.shape[-1]) if self.base_model in SAMPLE_MODELS else X

    def _proba(self, Z: np.ndarray) -> np.ndarray:
        if self.params is not None:
            return np.exp(log_softmax_np(self._predict(self.params, Z)))
        if hasattr(self.estimator, "predict_proba"):
            return self._estimator_call(self.estimator.predict_proba, Z)
        onehot = np.zeros((len(Z), self.num_classes))  # SVC without probability: hard votes
        onehot[np.arange(len(Z)), self._estimator_call(self.estimator.predict, Z)] = 1.0
        return onehot

    def _estimator_call(self, method, Z: np.ndarray) -> np.ndarray:
        """An estimator's prediction ``method(Z)``; an SVM's on every core (:func:`in_threads`:
        the forest and MiniRocket use them already)."""
        return in_threads(method, Z) if self.base_model == "svm" else method(Z)

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities: (n, K) per window, or (n·l, K) for the per-sample models."""
        p = self._proba(self._inputs(X))
        if self.model in POOLED:
            n = np.shape(X)[0]
            return pool_log_proba(p.reshape(n, -1, p.shape[-1]))
        return p

    def predict(self, X) -> np.ndarray:
        """Labels: (n,) per window, or (n·l,) for the per-sample models."""
        if self.params is None and self.model in SAMPLE_MODELS:  # SVC's own ovo vote
            return self._estimator_call(self.estimator.predict, self._inputs(X)).astype(np.int64)
        return self.predict_proba(X).argmax(-1)

    def evaluate(self, X, y) -> dict[str, Any]:
        """Accuracy, confusion matrix (rows: true class) and per-class recall."""
        X, y = _check_inputs(X, y, num_features=self.num_features, num_classes=self.num_classes)
        return score_labels(self.predict(X), y if self.temporal else np.repeat(y, X.shape[1]), self.num_classes)

    def save(self, directory: str | Path, *, like: Gate | None = None) -> Path:
        """Write the gate to ``directory`` (``gate.json`` last); :func:`load` reads it back.
        In a job of several processes only process 0 writes (all hold the same gate).
        An estimator that this process pickled already, or loaded, and has not changed since
        (the forest of two twin gates that selected one grid point, a grid search's checkpointed
        point, a loaded gate saved elsewhere) is hard-linked from that file, not written again (a
        D10 forest is 1.6 GB; :func:`auvjax.files.write_pickle_atomic`); where the file system
        cannot link, it is written. ``like`` (session 51: a saved gate holding this very
        estimator) is no longer needed for that, and is accepted for the callers that pass it."""
        d = Path(directory).absolute()
        if not is_primary():
            return d
        _clear_saved(d)
        self.saved_to = d
        meta = {"model": self.model, "num_classes": self.num_classes,
                "scaler": {"mean": self.scaler.mean.tolist(), "std": self.scaler.std.tolist()},
                "history": self.history.as_dict() if self.history else None, "info": self.info,
                "model_kwargs": self.model_kwargs, "train_time_s": self.train_time_s,
                "num_params": self.num_params, "format": "auvjax.gate", "format_version": 1}
        if self.params is not None:
            with ocp.StandardCheckpointer(**process_local_checkpointing()) as ckpt:
                # as NumPy arrays: no device layout is saved (load puts them on its own device),
                # and with several processes orbax saves host-local arrays only in this form
                ckpt.save(d / "params", jax.device_get(self.params))
        else:
            write_pickle_atomic(d / "estimator.pkl", self.estimator, link_unchanged=True)
        write_text_atomic(d / "gate.json", json.dumps(meta, indent=1))  # last: it marks a whole save
        return d


def _clear_saved(d: Path, keep: set[str] = frozenset()) -> None:
    """Make ``d`` an empty place to save into, but for the member folders in ``keep``: over an
    earlier save, first unmark it (a kill half-way leaves nothing loadable), then drop what a
    gate or an ensemble left there."""
    if d.exists() and not d.is_dir():
        raise GateError(f"{d} is a file: a gate is saved into a folder")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GateError(f"cannot save a gate into {d}: {exc.strerror or exc}") from None
    for marker in ("gate.json", ENSEMBLE_FILE):
        (d / marker).unlink(missing_ok=True)
    for part in ("params", *(p.name for p in d.glob("member_*") if p.name not in keep)):
        if (d / part).exists():
            shutil.rmtree(d / part)
    (d / "estimator.pkl").unlink(missing_ok=True)


def scored_in_one_pass(gates: list[Gate]) -> bool:
    """Whether ``gates`` hold one forest or one MLP network and scaler (twins from ``fit_twins``
    that selected one grid point; the MLP's always), so that :func:`evaluate_twins` scores them
    all from one pass of it."""
    first = gates[0]
    return (first.base_model in ("rf", "mlp")  # their per-sample label: the argmax of their probabilities
            and all(g.estimator is first.estimator and g.params is first.params and g.scaler is first.scaler
                    and g.base_model == first.base_model for g in gates))


def evaluate_twins(gates: list[Gate], X, y) -> list[dict[str, Any]]:
    """:meth:`Gate.evaluate` of each of ``gates``, the same dictionaries; where they are
    :func:`scored_in_one_pass`, from one pass over the samples, each pooled form pooling those
    probabilities. Other gates are evaluated one by one."""
    if not scored_in_one_pass(gates):
        return [g.evaluate(X, y) for g in gates]
    first = gates[0]
    X, y = _check_inputs(X, y, num_features=first.num_features, num_classes=first.num_classes)
    p = first._proba(first._inputs(X))  # (n·l, K)
    window_p = pool_log_proba(p.reshape(len(X), -1, p.shape[-1]))
    return [score_labels(window_p.argmax(-1), y, g.num_classes) if g.temporal
            else score_labels(p.argmax(-1), np.repeat(y, X.shape[1]), g.num_classes) for g in gates]


def score_labels(pred: np.ndarray, truth: np.ndarray, num_classes: int) -> dict[str, Any]:
    """Accuracy, confusion matrix (rows: true class) and per-class recall of predicted labels
    ``pred`` (n,) against ``truth`` (n,)."""
    cm = np.zeros((num_classes, num_classes), dtype=np.int64)
    np.add.at(cm, (truth, pred), 1)
    support = cm.sum(1)
    recall = np.where(support > 0, np.diag(cm) / np.maximum(support, 1), np.nan)
    return {"accuracy": float((pred == truth).mean()), "confusion_matrix": cm.tolist(),
            "per_class_recall": recall.tolist(), "samples": int(len(truth))}


PROBA_FLOOR = 1e-30  # a zero probability, as the ensembles' geometric mean takes it


def geometric_mean_proba(probas) -> np.ndarray:
    """Normalised geometric mean (n, K) of several gates' class probabilities, each (n, K): the
    softmax of their mean log-probability (a zero is taken as :data:`PROBA_FLOOR`)."""
    log_p = np.mean([np.log(np.clip(p, PROBA_FLOOR, None)) for p in probas], axis=0)
    return np.exp(log_softmax_np(log_p))


class Ensemble:
    """Several trained window-level gates of one task, used as one gate.

    A window's class probabilities are the normalised geometric mean of the members' (the
    softmax of their mean log-probability), so a class that one member rules out confidently
    loses. ``predict_proba`` (n, K), ``predict`` (n,) and ``evaluate`` work as :class:`Gate`'s;
    ``num_params`` is the members' sum (None when one has no count). Members are saved and
    loaded as gates of their own (:func:`load_ensemble`)."""

    temporal = True

    def __init__(self, gates):
        self.gates = list(gates)
        if len(self.gates) < 2:
            raise GateError(f"an ensemble needs at least two gates, got {len(self.gates)}")
        per_sample = [g.model for g in self.gates if not g.temporal]
        if per_sample:
            raise GateError(f"an ensemble combines gates that label windows; {per_sample} label single samples "
                            "(their window-level forms: mlp_window, svm_window, rf_window)")
        shapes = sorted({(g.num_classes, g.num_features) for g in self.gates})
        if len(shapes) > 1:
            raise GateError(f"the gates of an ensemble must share their classes and features; got (classes, "
                            f"features) {shapes}")
        self.num_classes, self.num_features = shapes[0]
        named = {tuple(g.feature_names) for g in self.gates if getattr(g, "feature_names", None) is not None}
        if len(named) > 1:
            raise GateError(f"the gates of an ensemble must read the same features; got {sorted(named)}")
        self.feature_names = list(named.pop()) if named else None

    @property
    def model(self) -> str:
        """The members' model, or ``"ensemble"`` when they are of several kinds."""
        kinds = {g.model for g in self.gates}
        return kinds.pop() if len(kinds) == 1 else "ensemble"

    @property
    def num_params(self) -> int | None:
        counts = [g.num_params for g in self.gates]
        return None if None in counts else sum(counts)

    @property
    def train_time_s(self) -> float:
        """The members' training times, summed (s)."""
        return float(sum(g.train_time_s for g in self.gates))

    def save(self, directory: str | Path) -> Path:
        """Write the members to ``directory``/member_0, member_1, ... and ``ensemble.json``
        last; :func:`load_ensemble` reads it back. A member saved to (or loaded from) its folder
        there already is kept as it is, not written again (so a kill cannot lose it)."""
        d = Path(directory).absolute()
        if not is_primary():
            return d
        there = {f"member_{k}" for k, g in enumerate(self.gates)
                 if g.saved_to == d / f"member_{k}" and (d / f"member_{k}" / "gate.json").exists()}
        _clear_saved(d, keep=there)
        for k, g in enumerate(self.gates):
            if f"member_{k}" not in there:
                g.save(d / f"member_{k}")
        meta = {"members": len(self.gates), "model": self.model, "format": "auvjax.ensemble", "format_version": 1}
        write_text_atomic(d / ENSEMBLE_FILE, json.dumps(meta, indent=1))
        return d

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities (n, K) of the windows X (n, l, f)."""
        X, _ = _check_inputs(X, num_features=self.num_features)
        return geometric_mean_proba([g.predict_proba(X) for g in self.gates])

    def predict(self, X) -> np.ndarray:
        return self.predict_proba(X).argmax(-1)

    def evaluate(self, X, y) -> dict[str, Any]:
        """Accuracy, confusion matrix (rows: true class) and per-class recall."""
        return self.evaluate_members(X, y)[0]

    def evaluate_members(self, X, y) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """:meth:`evaluate` of the ensemble and of each member, from one forward pass of each."""
        X, y = _check_inputs(X, y, num_features=self.num_features, num_classes=self.num_classes)
        probas = [g.predict_proba(X) for g in self.gates]
        return (score_labels(geometric_mean_proba(probas).argmax(-1), y, self.num_classes),
                [score_labels(p.argmax(-1), y, self.num_classes) for p in probas])


def load_ensemble(directories) -> Ensemble:
    """An :class:`Ensemble`: the one saved in a directory (:meth:`Ensemble.save`), or one of the
    gates saved in a list of directories (:meth:`Gate.save`)."""
    if isinstance(directories, (str, os.PathLike)):
        d = Path(directories).absolute()
        try:
            meta = json.loads((d / ENSEMBLE_FILE).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise GateError(f"{d}: not a saved auvjax ensemble ({exc})") from None
        if meta.get("format") != "auvjax.ensemble":
            raise GateError(f"{d}: not a saved auvjax ensemble")
        directories = [d / f"member_{k}" for k in range(int(meta["members"]))]
    return Ensemble([load(d) for d in directories])


def fit_ensemble(X_train, y_train, X_val, y_val, model: str = "light_lstm", *, members: int = 3, seed: int = 0,
                 workdir: str | Path | None = None, **overrides) -> Ensemble:
    """Train ``members`` gates that differ in their seed only (``seed``, ``seed`` + 1, ...: the
    initial weights, batch order and dropout of the neural gates) and combine them as an
    :class:`Ensemble`. Member k checkpoints into ``workdir``/member_k; the other arguments
    are :func:`fit`'s."""
    if isinstance(members, bool) or not isinstance(members, (int, np.integer)) or members < 2:
        raise GateError(f"an ensemble needs members >= 2 (an integer), got {members!r}")
    if model in SAMPLE_MODELS:
        raise GateError(f"an ensemble combines gates that label windows, not {model!r} (its window-level form: "
                        f"{model}_window)")
    if model == "residual":
        raise GateError("the residual gate has no seed: its members would all be one gate")
    return Ensemble([fit(X_train, y_train, X_val, y_val, model=model, seed=seed + k,
                         workdir=None if workdir is None else Path(workdir) / f"member_{k}", **overrides)
                     for k in range(members)])


def load_saved(directory: str | Path) -> Gate | Ensemble:
    """The gate (:meth:`Gate.save`) or the ensemble (:meth:`Ensemble.save`) saved in ``directory``."""
    return load_ensemble(directory) if (Path(directory) / ENSEMBLE_FILE).exists() else load(directory)


def load(directory: str | Path) -> Gate:
    """A gate saved by :meth:`Gate.save`."""
    d = Path(directory).absolute()
    if (d / ENSEMBLE_FILE).exists():
        raise GateError(f"{d} holds an ensemble of gates: load it with auvjax.gate.load_ensemble")
    try:
        meta = json.loads((d / "gate.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise GateError(f"{d}: not a saved auvjax gate ({exc})") from None
    if meta.get("format") != "auvjax.gate":
        raise GateError(f"{d}: not a saved auvjax gate")
    scaler = Scaler(np.asarray(meta["scaler"]["mean"]), np.asarray(meta["scaler"]["std"]))
    hist = History(**meta["history"]) if meta.get("history") else None
    if meta.get("model") not in MODELS:
        raise GateError(f"{d}: unknown model {meta.get('model')!r} in gate.json; valid models: {list(MODELS)}")
    part = d / ("params" if meta["model"] in NEURAL else "estimator.pkl")
    if not part.exists():
        raise GateError(f"{d}: {part.name} is missing; the gate was not saved whole")
    if meta["model"] in NEURAL:
        base = POOLED.get(meta["model"], meta["model"])
        model = build_model(base, meta["num_classes"], **meta["model_kwargs"])
        x0 = init_input(model, scaler.mean.shape[0])
        # onto this process's first device, whatever devices the gate was trained and saved on
        # (data-parallel training saves arrays replicated over several)
        here = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=here),
                                jax.eval_shape(lambda: model.init(jax.random.key(0), x0)["params"]))
        try:
            with ocp.StandardCheckpointer(**process_local_checkpointing()) as ckpt:
                params = ckpt.restore(d / "params", abstract)
        except Exception as exc:  # orbax and tensorstore raise many kinds: one message for all
            raise GateError(f"{d}: the saved parameters (params/) do not read back; damaged or saved by another "
                            f"architecture ({type(exc).__name__}: {str(exc)[:200]})") from None
        gate = Gate(meta["model"], meta["num_classes"], scaler, model, params=params, history=hist,
                    info=meta["info"], model_kwargs=meta["model_kwargs"], train_time_s=meta["train_time_s"])
    else:
        try:
            estimator = read_pickle(d / "estimator.pkl")
        except Exception as exc:  # truncated or damaged: EOFError, UnpicklingError, ...
            raise GateError(f"{d}: estimator.pkl does not read back, damaged ({type(exc).__name__}: {exc})") from None
        cls = type(estimator)
        if (cls.__module__, cls.__name__) == ("sklearn.ensemble._forest", "RandomForestClassifier"):
            # saved before session 51: scikit-learn's own forest
            from auvjax.gate.forest import Forest  # the same state, the deterministic probabilities

            estimator.__class__ = Forest
        gate = Gate(meta["model"], meta["num_classes"], scaler, estimator,
                    history=hist, info=meta["info"], train_time_s=meta["train_time_s"])
    gate.saved_to = d
    return gate


# options of the models that are not trained by the optax loop
ESTIMATOR_OPTIONS = {
    "svm": ("grid", "svm_max_samples", "seed", "n_jobs"),
    "rf": ("grid", "seed", "n_jobs"),
    "minirocket": ("n_kernels", "seed", "n_jobs"),
    "residual": ("features", "commands", "fit_samples", "ridge", "sigma_floor"),
}
# fit()'s keywords that are not a model's options (check_options passes them by)
FIT_KEYWORDS = ("workdir", "crop_length", "restart_mismatched", "teacher_proba", "feature_names")


def _feature_names(names, num_features: int, residual_features=None) -> list[str] | None:
    """:func:`fit`'s ``feature_names``, checked (one distinct, non-empty name per feature), or the
    residual gate's ``features`` where not given (which that gate checks itself)."""
    if names is None:
        return None if residual_features is None else list(residual_features)
    names = list(names)
    named = all(isinstance(n, str) and n for n in names)
    if len(names) != num_features or len(set(names)) != len(names) or not named:
        raise GateError(f"feature_names must name each of the {num_features} features once, got {names}")
    if residual_features is not None and list(residual_features) != names:
        raise GateError(f"feature_names {names} and the residual gate's features {list(residual_features)} differ")
    return names


def _estimator_options(model: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The options of an SVM, forest, MiniRocket or residual gate, taken from ``overrides`` (which
    must hold nothing else) and checked as far as they can be without data."""
    base = POOLED.get(model, model)
    allowed = ESTIMATOR_OPTIONS[base]
    kw = {k: overrides.pop(k) for k in allowed if k in overrides}
    if overrides:
        raise GateError(f"unknown options for {model}: {sorted(overrides)}; valid: {list(allowed)}")
    if base == "residual":
        if "features" not in kw:
            raise GateError("the residual gate needs the feature names: fit(..., features=[...])")
        check_residual_options(**kw)
    elif base == "minirocket":
        check_n_kernels(kw.get("n_kernels", 10_000))
    else:
        grid_points(base, kw.get("grid"), seed=kw.get("seed", 0), pooled=model in POOLED)
    return kw


def _network_options(model: str, overrides: dict[str, Any], num_features: int):
    """(TrainConfig, architecture options, per-feature training noise std or None) of a neural
    gate, taken from ``overrides`` (which may keep only what the caller checks itself)."""
    base = POOLED.get(model, model)
    train_keys = {f.name for f in fields(TrainConfig)}
    tcfg = TrainConfig(**{k: overrides.pop(k) for k in list(overrides) if k in train_keys}).validate()
    arch = {k: overrides.pop(k) for k in ("hidden", "dense", "dropout", "readout", "remat") if k in overrides}
    for option in ("readout", "remat"):
        if option in arch and base not in TEMPORAL:
            raise GateError(f"{option} is an option of the recurrent gates {sorted(TEMPORAL)}, not of {model}")
    augment = _augment_std(overrides.pop("augment_noise_std", None), num_features)
    if overrides:
        raise GateError(f"unknown options {sorted(overrides)}; training options: "
                        f"{sorted(train_keys | {'augment_noise_std'})}")
    build_model(base, 2, **arch)  # the layer sizes, dropout, readout and remat
    return tcfg, arch, augment


def check_options(model: str, num_features: int, **options) -> None:
    """Raise the :class:`GateError` that :func:`fit` would raise for ``options`` alone, whatever
    the data: an unknown model or option, a training setting or layer size out of range, a grid
    point scikit-learn refuses. :func:`fit`'s own keywords (``workdir``, ``crop_length``, ...)
    are accepted and not checked. ``python -m auvjax.run`` checks every selected model so before
    it makes its data or trains a gate."""
    if model not in MODELS:
        raise GateError(f"unknown model {model!r}; valid models: {list(MODELS)}")
    overrides = {k: v for k, v in options.items() if k not in FIT_KEYWORDS}
    if POOLED.get(model, model) in ESTIMATOR_OPTIONS:
        _estimator_options(model, overrides)
    else:
        _network_options(model, overrides, num_features)


def _fit_estimator(model, Ztr, y_train, Zva, y_val, overrides, twin: str | None = None,
                   workdir: str | Path | None = None) -> list[tuple[Any, dict]]:
    """SVM, RF (per sample or pooled), MiniRocket or the residual gate on the scaled windows Z:
    [(estimator, info)], and a second pair for the forest's ``twin`` from the same grid fits.
    ``workdir``: where the SVM's and the forest's grid searches keep their progress."""
    base = POOLED.get(model, model)
    kw = _estimator_options(model, overrides)
    if base == "residual":
        return [fit_residual(Ztr, y_train, Zva, y_val, **kw)]  # identity scaler: physical units
    if base == "minirocket":
        return [fit_minirocket(Ztr, y_train, Zva, y_val, **kw)]
    f, l, lv = Ztr.shape[2], Ztr.shape[1], Zva.shape[1]
    pool_lengths = [lv if m in POOLED else None for m in (model, twin) if m is not None]
    return grid_search(base, Ztr.reshape(-1, f), np.repeat(y_train, l), Zva.reshape(-1, f), np.repeat(y_val, lv),
                       pool_lengths, workdir=workdir, **kw)


def fit(X_train, y_train, X_val, y_val, model: str = "light_lstm", *, workdir: str | Path | None = None,
        crop_length: int | None = None, restart_mismatched: bool = False, teacher_proba=None,
        feature_names: Sequence[str] | None = None, **overrides) -> Gate:
    """Train a gate.

    ``feature_names``: the names of X's features, in order; kept with the gate
    (:attr:`Gate.feature_names`, saved), so that whoever streams or scores it later can check
    that they give it the same features (``python -m auvjax.monitor gate=PATH`` does).

    ``workdir``: where the training keeps its progress, so that a killed fit resumes there: the
    neural gates' orbax checkpoints, the SVM's and the forest's grid searches (the points
    scored and the best estimators so far). ``crop_length`` (windows of ``X_train`` longer than it, e.g. from
    ``make_splits(..., train_jitter=J)``): the LSTM gates train on a window of this length
    at a random offset in each training window, redrawn every step; every other model
    trains on the first ``crop_length`` samples of each. ``restart_mismatched``: a checkpoint
    in ``workdir`` of another training setup is deleted and the training starts from scratch
    (default: a ``GateError``). ``teacher_proba`` (n, K), with ``distill_weight`` = w > 0
    (LSTM gates): a teacher's class probabilities of the training windows, which take weight w
    in the training targets (knowledge distillation, :mod:`auvjax.gate.distill`; validation
    still scores the labels).

    Overrides: ``TrainConfig`` fields (neural models), layer sizes (``hidden``, ``dense``,
    ``dropout``), ``readout`` (LSTM gates: the head reads the ``"last"`` hidden state, the
    default, or the ``"mean"`` over the window), ``remat`` (LSTM gates: recompute the cells'
    gates in the backward pass, the Light LSTM's default, faster with glibc's malloc; or store
    them, the LSTM's, faster with tcmalloc), ``augment_noise_std`` (neural models: fresh
    Gaussian noise of this std, one value or one per feature in the physical units of X,
    added to every training batch), ``grid``, ``svm_max_samples``, ``seed``, ``n_jobs``
    (SVM, RF), ``n_kernels``, ``seed``, ``n_jobs`` (MiniRocket) or ``features``,
    ``fit_samples``, ``ridge``, ``sigma_floor`` (residual)."""
    return _fit_gates(X_train, y_train, X_val, y_val, model, workdir=workdir, crop_length=crop_length,
                      restart_mismatched=restart_mismatched, teacher_proba=teacher_proba, feature_names=feature_names,
                      **overrides)[model]


def fit_twins(X_train, y_train, X_val, y_val, model: str, **options) -> dict[str, Gate]:
    """``model`` and its twin (:data:`TWINS`), {name: gate}, from one fit: the gates :func:`fit`
    would make of each, score for score. The MLP's network is trained once and serves both
    (:meth:`Gate.as_model`); each point of the forest's grid is fitted once and scored on
    per-sample and on window-level validation, and each gate keeps its own selection. Both
    gates' ``train_time_s`` is that one fit's."""
    if model not in TWINS:
        raise GateError(f"{model!r} has no twin; twins: {sorted(TWINS)}")
    return _fit_gates(X_train, y_train, X_val, y_val, model, twin=True, **options)


def _fit_gates(X_train, y_train, X_val, y_val, model: str, *, workdir: str | Path | None = None,
               crop_length: int | None = None, restart_mismatched: bool = False, teacher_proba=None,
               twin: bool = False, feature_names: Sequence[str] | None = None, **overrides) -> dict[str, Gate]:
    """:func:`fit`'s work: {model: gate}, with ``twin`` also {TWINS[model]: gate} (:func:`fit_twins`)."""
    if model not in MODELS:
        raise GateError(f"unknown model {model!r}; valid models: {list(MODELS)}")
    X_train, y_train = _check_inputs(X_train, y_train, name="X_train")
    checked = _feature_names(feature_names, X_train.shape[2],
                             overrides.get("features") if model == "residual" else None)
    named = {} if checked is None else {"feature_names": checked}  # (kept in every gate's info)
    classes = np.unique(y_train)
    K = int(classes.max()) + 1
    if K < 2:
        raise GateError("the training labels hold one class only; a gate needs at least two")
    missing = sorted(set(range(K)) - set(classes.tolist()))
    if missing:
        raise GateError(f"classes {missing} are missing from the training labels (classes must be 0..K-1)")
    X_val, y_val = _check_inputs(X_val, y_val, num_features=X_train.shape[2], num_classes=K, name="X_val")
    base = POOLED.get(model, model)
    if crop_length is not None:
        crop_length = int(crop_length)
        if not 1 <= crop_length <= X_train.shape[1]:
            raise GateError(f"crop_length must be in 1..{X_train.shape[1]} (the training windows' length), "
                            f"got {crop_length}")
        if base not in TEMPORAL:  # fixed windows: the grid's, without the spare steps
            X_train = X_train[:, :crop_length]
        if crop_length == X_train.shape[1]:
            crop_length = None
    if teacher_proba is not None and (base not in TEMPORAL or crop_length is not None):
        raise GateError(f"distillation trains the recurrent gates {sorted(TEMPORAL)} on the windows the teacher "
                        "scored: " + (f"not {model}" if base not in TEMPORAL else "not on random crops (crop_length)"))
    scaler = Scaler.identity(X_train.shape[2]) if model == "residual" else Scaler.fit(X_train)
    Ztr, Zva = scaler(X_train), scaler(X_val)
    t0 = time.perf_counter()
    names = (model, TWINS[model]) if twin else (model,)
    if base in ESTIMATOR_OPTIONS:
        fitted = _fit_estimator(model, Ztr, y_train, Zva, y_val, overrides, twin=names[1] if twin else None,
                                workdir=workdir)
        fit_s = time.perf_counter() - t0 + fitted[0][1].get("resumed", {}).get("seconds", 0.0)
        return {m: Gate(m, K, scaler, est, info={**info, **named}, train_time_s=fit_s)
                for m, (est, info) in zip(names, fitted)}
    tcfg, arch, augment = _network_options(model, overrides, X_train.shape[2])
    if (teacher_proba is None) != (tcfg.distill_weight == 0):
        raise GateError("knowledge distillation needs both teacher_proba and distill_weight > 0, got "
                        + ("teacher_proba without distill_weight" if teacher_proba is not None
                           else f"distill_weight = {tcfg.distill_weight} without teacher_proba"))
    net = build_model(base, K, **arch)
    if base not in TEMPORAL:  # per-sample model: every sample of every window
        f = X_train.shape[2]
        Ztr, ytr = Ztr.reshape(-1, f), np.repeat(y_train, X_train.shape[1])
        Zva, yva = Zva.reshape(-1, f), np.repeat(y_val, X_val.shape[1])
    else:
        ytr, yva = y_train, y_val
    if teacher_proba is not None:
        ytr = distillation_targets(y_train, teacher_proba, tcfg.distill_weight, K)
    params, hist = train_network(net, Ztr, ytr, Zva, yva, tcfg, workdir=workdir, desc=f"training {model}",
                                 augment_std=None if augment is None else augment / scaler.std,
                                 crop_length=crop_length, restart_mismatched=restart_mismatched)
    info = {"train": asdict(tcfg), **named}
    if augment is not None:
        info["augment_noise_std"] = augment.tolist()
    if crop_length is not None:
        info["random_crop"] = {"length": crop_length, "from": int(X_train.shape[1])}
    # a resumed run counts the epochs that earlier runs trained, too
    gate = Gate(model, K, scaler, net, params=params, history=hist, info=info,
                model_kwargs=arch, train_time_s=time.perf_counter() - t0 + hist.restored_s)
    return {m: gate if m == model else gate.as_model(m) for m in names}


def _augment_std(std, num_features: int) -> np.ndarray | None:
    """``augment_noise_std`` as one std per feature (None when it adds nothing)."""
    if std is None:
        return None
    try:
        arr = np.broadcast_to(np.asarray(std, float), (num_features,)).copy()
    except (TypeError, ValueError):
        raise GateError(f"augment_noise_std must be one number or one per feature ({num_features}), "
                        f"got {std!r}") from None
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise GateError(f"augment_noise_std must be finite and >= 0, got {std!r}")
    return arr if np.any(arr > 0) else None


def cached_gate(directory: str | Path, make) -> tuple[Gate, bool]:
    """The gate saved in ``directory`` if there is one, else ``make(workdir)`` saved there.

    The save is atomic (written next to the target, then renamed), so a killed job never
    leaves a half-saved gate to be loaded later; ``make`` gets ``directory``.ckpt as its
    checkpoint folder, so a killed training resumes. Returns (gate, loaded)."""
    d = Path(directory).absolute()
    if (d / "gate.json").exists():
        return load(d), True
    d.parent.mkdir(parents=True, exist_ok=True)
    workdir = d.with_name(d.name + ".ckpt")
    gate = make(workdir)
    tmp = Path(tempfile.mkdtemp(dir=d.parent, prefix=f".{d.name}."))
    gate.save(tmp)
    try:
        os.replace(tmp, d)
    except OSError:  # another job saved it first
        shutil.rmtree(tmp, ignore_errors=True)
    shutil.rmtree(workdir, ignore_errors=True)
    return gate, False


def fit_or_load(directory: str | Path, X_train, y_train, X_val, y_val, model: str = "light_lstm",
                **overrides) -> tuple[Gate, bool]:
    """:func:`fit` through :func:`cached_gate`. Returns (gate, loaded)."""
    return cached_gate(directory, lambda workdir: fit(X_train, y_train, X_val, y_val, model=model,
                                                      workdir=workdir if model in CHECKPOINTED else None,
                                                      **overrides))
