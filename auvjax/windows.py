"""Splits, windows, sensor noise and scaling for the context gates.

Protocol (the paper's, made explicit):

* **Class subsets**: the first K contexts (D3 = classes 0-2, D6 = 0-5, D10 = 0-9, ...).
* **Split** 60/20/20, consecutive per class: each context's time series is cut into
  contiguous train, validation and test blocks; no shuffling before the split and no
  window straddles two blocks.
* **Windows** of ``series_length`` samples with ``stride`` (default: the length, so
  N = n × l) for the temporal models; the non-temporal models get the same samples
  flattened to (N, f). ``eval_stride`` sets the validation and test windows apart
  (default: ``stride``), so overlapping training windows can be scored on the paper's
  non-overlapping test windows.
* **Jitter**: ``train_jitter = J`` makes the training windows l + J samples long, on the
  same stride grid, for a training loop that crops a window of l at a random offset
  0..J from each, redrawn every step (``fit(..., crop_length=l)``): the training
  windows then start anywhere, not only on the grid. Validation and test are unchanged.
* **Noise**: optional Gaussian sensor noise, per-feature standard deviation in
  physical units, applied to all splits with its own seed. (With ``noisy_train=False``
  the training windows stay clean, for a training loop that draws fresh noise of the
  same std every batch: ``data.train_noise=resample``.)
* **Scaling**: standardisation fitted on the training windows only (:class:`Scaler`).
* **Logs** (:func:`log_windows`): a gate of one's own, from runs of a real vehicle in known
  contexts, one label per run; windows never straddle two runs.
* **Evaluation cap** (:func:`spread_windows`): for a model too slow to score every window
  (the 100-class SVM), evenly spaced windows of each class, so the subset still spans the
  whole block in time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from auvjax.dataset import Dataset
from auvjax.errors import ConfigError
from auvjax.logs import Log

SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class Split:
    """Windows of one split: X (n, l, f) in physical units and integer labels y (n,)."""

    X: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class Scaler:
    """Per-feature standardisation (x - mean) / std."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def identity(cls, num_features: int) -> Scaler:
        """No scaling: for models that work in physical units."""
        return cls(np.zeros(num_features), np.ones(num_features))

    @classmethod
    def fit(cls, X: np.ndarray) -> Scaler:
        flat = X.reshape(-1, X.shape[-1])
        std = flat.std(axis=0)
        return cls(flat.mean(axis=0), np.where(std > 0, std, 1.0))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean) / self.std


def add_noise(x: np.ndarray, std: float | Sequence[float], seed: int) -> np.ndarray:
    """x + N(0, std²) per feature (std in the features' physical units)."""
    std = np.broadcast_to(np.asarray(std, float), (x.shape[-1],))
    if np.any(std < 0):
        raise ConfigError(f"noise std must be >= 0, got {std}")
    if not np.any(std > 0):
        return x
    return x + np.random.default_rng(seed).normal(size=x.shape) * std


def spread_windows(split: Split, per_class: int) -> Split:
    """At most ``per_class`` windows of each class, evenly spaced in that class's order
    (deterministic: no seed; in time order, as :func:`make_splits` emits them)."""
    if per_class < 1:
        raise ConfigError(f"eval_windows_per_class must be >= 1, got {per_class}")
    keep = []
    for c in np.unique(split.y):
        idx = np.flatnonzero(split.y == c)
        keep.append(idx[np.unique(np.linspace(0, len(idx) - 1, min(per_class, len(idx))).round().astype(int))])
    keep = np.sort(np.concatenate(keep))
    return Split(split.X[keep], split.y[keep])


def _windows(series: np.ndarray, length: int, stride: int) -> np.ndarray:
    T = series.shape[0]
    starts = np.arange(0, T - length + 1, stride)
    return np.stack([series[s:s + length] for s in starts]) if len(starts) else np.empty((0, length, series.shape[1]))


def resolve_strides(series_length: int, stride: int | None = None,
                    eval_stride: int | None = None) -> tuple[int, int]:
    """The (training, val/test) window strides: ``stride`` defaults to the window length,
    ``eval_stride`` to ``stride``."""
    stride = series_length if stride is None else int(stride)
    return stride, stride if eval_stride is None else int(eval_stride)


def make_splits(
    ds: Dataset,
    num_classes: int | None = None,
    features: Sequence[str] = ("udot", "vdot", "rdot", "u", "v", "r", "th1", "th2", "th3"),
    series_length: int = 100,
    stride: int | None = None,
    eval_stride: int | None = None,
    fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
    noise_std: float | Sequence[float] = 0.0,
    noise_seed: int = 1,
    noisy_train: bool = True,
    clean_train: bool = False,
    train_jitter: int = 0,
) -> dict[str, Split]:
    """Train/val/test windows of the first ``num_classes`` contexts of ``ds``.

    ``noisy_train=False`` leaves the training windows clean (for training that draws
    its own noise each batch); val and test get the same noise either way.
    ``clean_train=True`` adds the clean training windows as ``"train_clean"`` beside
    the noisy ones (same windows, same order), from the same pass. ``train_jitter = J``
    makes the training windows ``series_length + J`` samples long (same starts)."""
    K = ds.num_contexts if num_classes is None else int(num_classes)
    if not 1 <= K <= ds.num_contexts:
        raise ConfigError(f"num_classes = {K}, but the dataset has {ds.num_contexts} contexts")
    stride, eval_stride = resolve_strides(series_length, stride, eval_stride)
    if series_length < 1 or stride < 1 or eval_stride < 1:
        raise ConfigError("series_length, stride and eval_stride must be >= 1")
    if train_jitter < 0:
        raise ConfigError(f"train_jitter must be >= 0, got {train_jitter}")
    T = ds.states.shape[1]
    bounds = np.floor(np.cumsum((0.0,) + tuple(fractions)) * T).astype(int)
    shortest = int(np.diff(bounds).min())
    if series_length > shortest:
        raise ConfigError(f"series_length = {series_length} is longer than the shortest split "
                          f"({shortest} samples of {T}): use a shorter window or a longer dataset")
    train_length = series_length + int(train_jitter)
    if train_length > bounds[1] - bounds[0]:
        raise ConfigError(f"series_length + train_jitter = {train_length} is longer than the training split "
                          f"({bounds[1] - bounds[0]} samples)")
    clean = ds.features(list(features))[:K]
    X = add_noise(clean, noise_std, noise_seed)
    labels = ds.labels[:K]
    out = {}
    for i, name in enumerate(SPLITS):
        step, length = (stride, train_length) if name == "train" else (eval_stride, series_length)
        src = clean if name == "train" and not noisy_train else X
        parts = [_windows(src[c, bounds[i]:bounds[i + 1]], length, step) for c in range(K)]
        y = np.concatenate([np.full(len(p), labels[c], dtype=np.int64) for c, p in enumerate(parts)])
        out[name] = Split(np.concatenate(parts), y)
        if name == "train" and clean_train:
            out["train_clean"] = Split(np.concatenate(
                [_windows(clean[c, bounds[i]:bounds[i + 1]], length, step) for c in range(K)]), y)
    return out


def log_windows(log: Log, labels: Mapping[int, int], features: Sequence[str], series_length: int,
                stride: int | None = None) -> Split:
    """Windows of a log's runs, each run in the context ``labels[run_id]``: X (n, l, f) of
    ``features`` (by :meth:`auvjax.logs.Run.columns`' names: velocities, accelerations, logged
    or differenced, and the log's command columns) and y (n,), run by run in the log's order,
    windows starting every ``stride`` samples (default: the length) within a run. Pass it the
    runs of one split (``log.select([...])``) and give the gate's ``fit`` the splits."""
    stride = series_length if stride is None else int(stride)
    if series_length < 1 or stride < 1:
        raise ConfigError(f"series_length and stride must be >= 1, got {series_length} and {stride}")
    unlabelled = [r.run_id for r in log.runs if r.run_id not in labels]
    if unlabelled:
        raise ConfigError(f"{log.source}: runs {unlabelled} have no label (labels name runs {sorted(labels)}); "
                          "pass log.select([...]) of the labelled runs")
    Xs, ys = [], []
    for run in log.runs:
        cols = log.columns(run)
        unknown = [f for f in features if f not in cols]
        if unknown:
            raise ConfigError(f"{log.source}: no column for features {unknown}; a log gives {list(cols)}")
        w = _windows(np.stack([cols[f] for f in features], -1), series_length, stride)
        Xs.append(w), ys.append(np.full(len(w), int(labels[run.run_id]), dtype=np.int64))
    X = np.concatenate(Xs)
    if not len(X):
        raise ConfigError(f"{log.source}: runs {log.run_ids} are all shorter than one window of {series_length} "
                          "samples")
    return Split(X, np.concatenate(ys))
