import os

import numpy as np
import pytest

import auvjax  # noqa: F401  (enables float64)
from auvjax.vehicle import load_vehicle, to_planar

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DAGON_CSV = os.path.join(os.path.dirname(ROOT), "shared", "data", "dagon", "dagon_runs.csv")


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle("dagon_provisional")


@pytest.fixture(scope="session")
def planar(vehicle):
    return to_planar(vehicle)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
