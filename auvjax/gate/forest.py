"""A random forest whose class probabilities do not depend on the thread schedule.

scikit-learn's ``RandomForestClassifier.predict_proba`` adds each tree's probabilities into one
float array from its worker threads in the order they finish, so the sum's last bits follow the
schedule: two calls on the same samples can differ by an ulp, and a near-tie between two classes
can then take either label. :class:`Forest` is that estimator with one change: the trees'
probabilities are rounded to a fixed-point grid (2**-46 for 100 trees, 2**-44 for 300) and
summed there, where float64 addition is exact and so the same in any order. The result is the same
bit for bit in every call, for any ``n_jobs`` and on any number of cores, within half a grid step
of the floating-point mean, at the same speed and memory (one tree over all samples a thread, as
scikit-learn's).
"""

from __future__ import annotations

import threading

import numpy as np
from joblib import Parallel, delayed
from scipy.sparse import issparse
from sklearn.ensemble import RandomForestClassifier
from sklearn.utils.validation import check_is_fitted


class Forest(RandomForestClassifier):
    """``sklearn.ensemble.RandomForestClassifier`` (the same parameters, fit and trees) whose
    ``predict_proba`` (and so ``predict``) is deterministic: see the module's docstring."""

    def predict_proba(self, X) -> np.ndarray:
        """Mean class probability of the trees, (n, n_classes), float64."""
        check_is_fitted(self)
        if self.n_outputs_ != 1 or issparse(X):
            return super().predict_proba(X)  # scikit-learn's sum (the gates use neither)
        first, *rest = self.estimators_
        p = first.predict_proba(X)  # checks X, as the forest's own predict_proba does
        X = np.ascontiguousarray(X, dtype=np.float32)
        unit = 2.0 ** (len(self.estimators_).bit_length() - 53)  # sums of the trees' units stay below 2**53
        total = _units(p, unit)
        lock = threading.Lock()

        def add(tree) -> None:
            units = _units(tree.predict_proba(X, check_input=False), unit)
            with lock:
                np.add(total, units, out=total)

        Parallel(n_jobs=self.n_jobs, require="sharedmem")(delayed(add)(tree) for tree in rest)
        return total * (unit / len(self.estimators_))


def _units(p: np.ndarray, unit: float) -> np.ndarray:
    """Probabilities (float64, overwritten) in whole units of ``unit`` (a power of two): integers,
    held exactly in float64, and so are their sums below 2**53."""
    np.multiply(p, 1.0 / unit, out=p)  # exact
    return np.rint(p, out=p)
