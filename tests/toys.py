"""Toy classification windows for the gate tests, in a module of their own: the test scripts that
run in subprocesses import it without the test modules' imports (the simulator among them)."""

import numpy as np


def toy(n_per_class=40, length=20, classes=3, seed=0):
    """Windows whose class sets the frequency of a sinusoid (feature 0) and a noisy level (feature 1)."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)
    X, y = [], []
    for c in range(classes):
        for _ in range(n_per_class):
            phase = rng.uniform(0, 2 * np.pi)
            w = np.stack([np.sin(0.3 * (c + 1) * t + phase), c + rng.normal(size=length) * 0.3], -1)
            X.append(w), y.append(c)
    return np.asarray(X), np.asarray(y)
