"""MiniRocket's input layout, and the compile of its numba kernels ahead of a fit.

aeon's MiniRocket takes windows as (n, channels, length); numba compiles one kernel per
array type, so every call reaches aeon as one C-contiguous float32 layout
(:func:`channels_first`). :func:`auvjax.gate.baselines.warm_up_minirocket` runs this file
as a script, ``python -P minirocket_warmup.py NUM_FEATURES``: by its path, so that the child
imports NumPy and aeon only, not the auvjax package's JAX stack (1-3 s of the child's start, on
the cold smoke job's critical path). It imports nothing from auvjax for that reason.
"""

import sys

import numpy as np


def channels_first(X: np.ndarray) -> np.ndarray:
    """Windows (n, length, f) of any layout -> a C-contiguous float32 (n, f, length) array."""
    return np.ascontiguousarray(np.asarray(X).transpose(0, 2, 1), dtype=np.float32)


def minirocket_classifier(n_kernels: int, seed: int, n_jobs: int):
    """aeon's ``MiniRocketClassifier`` (imported here: the ``tsc`` extra is optional)."""
    from aeon.classification.convolution_based import MiniRocketClassifier

    return MiniRocketClassifier(n_kernels=n_kernels, random_state=seed, n_jobs=n_jobs)


def compile_kernels(num_features: int) -> None:
    """Fit and predict on a few random windows of ``num_features`` channels, in the layout of a
    real fit, so that numba compiles (and caches on disk) the kernels that fit will load."""
    X = channels_first(np.random.default_rng(0).standard_normal((4, 9, num_features)))
    minirocket_classifier(84, 0, 1).fit(X, np.arange(4) % 2).predict(X)


if __name__ == "__main__":
    compile_kernels(int(sys.argv[1]))
