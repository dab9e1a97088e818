"""The paper's per-sample baselines (scikit-learn), hyperparameters chosen on validation.

* SVM: ``SVC(kernel="rbf", decision_function_shape="ovo")`` over a grid of C and γ.
  Its O(N²) cost needs a cap: it is fitted on a stratified subsample of at most
  ``svm_max_samples`` training samples (default 5,000); the subsample size is
  recorded in the gate's ``info``.
* Random forest: ``RandomForestClassifier`` over a grid of ``n_estimators`` and
  ``max_depth``.

Every grid point is fitted on train and scored on validation; the best is kept
(refitting on train+val would leak the validation split into model selection).
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np
from sklearn.ensemble import RandomForestClassifier
from sklearn.svm import SVC

GRIDS: dict[str, dict[str, list[Any]]] = {
    "svm": {"C": [1.0, 10.0, 100.0], "gamma": ["scale", 0.1, 1.0]},
    "rf": {"n_estimators": [100, 300], "max_depth": [None, 20]},
}


def _stratified_subsample(y: np.ndarray, max_samples: int, seed: int) -> np.ndarray:
    if len(y) <= max_samples:
        return np.arange(len(y))
    rng = np.random.default_rng(seed)
    classes = np.unique(y)
    per = max(1, max_samples // len(classes))
    idx = [rng.choice(np.flatnonzero(y == c), min(per, int((y == c).sum())), replace=False) for c in classes]
    return np.sort(np.concatenate(idx))


def fit_baseline(kind: str, X: np.ndarray, y: np.ndarray, X_val: np.ndarray, y_val: np.ndarray, *,
                 grid: dict[str, list[Any]] | None = None, seed: int = 0, svm_max_samples: int = 5000,
                 n_jobs: int = -1) -> tuple[Any, dict[str, Any]]:
    """Grid search on validation; returns (fitted estimator, info with the selection)."""
    grid = dict(GRIDS[kind] if grid is None else grid)
    info: dict[str, Any] = {"grid": grid, "scores": []}
    if kind == "svm":
        idx = _stratified_subsample(y, svm_max_samples, seed)
        X, y = X[idx], y[idx]
        info["train_samples_used"] = int(len(idx))
    best, best_score = None, -1.0
    t0 = time.perf_counter()
    for values in itertools.product(*grid.values()):
        hp = dict(zip(grid, values))
        if kind == "svm":
            est = SVC(kernel="rbf", decision_function_shape="ovo", random_state=seed, **hp)
        else:
            est = RandomForestClassifier(random_state=seed, n_jobs=n_jobs, **hp)
        est.fit(X, y)
        score = float((est.predict(X_val) == y_val).mean())
        info["scores"].append({"params": hp, "val_acc": score})
        if score > best_score:
            best, best_score, info["best"] = est, score, hp
    info["search_s"] = time.perf_counter() - t0
    return best, info
