"""The real Dagon logs (../shared/data/dagon/): loading, and the shipped identified model."""

import json
import os

import numpy as np
import pytest

from auvjax.dynamics import planar_feature_weights
from auvjax.logs import load_log
from auvjax.sysid import free_simulation, shift_commands
from auvjax.vehicle import load_vehicle, to_planar

from .conftest import DAGON_CSV, ROOT

pytestmark = pytest.mark.skipif(not os.path.exists(DAGON_CSV), reason="Dagon logs not present")


def test_loader_splits_the_six_runs():
    log = load_log(DAGON_CSV)
    assert log.run_ids == [1, 2, 3, 4, 5, 6]
    assert [len(r) for r in log.runs] == [990, 638, 1053, 3435, 671, 1170]
    assert all(r.nu_dot is not None for r in log.runs)
    from auvjax.logs import unit_warnings  # SI units, commands within Dagon's limits: no line

    assert unit_warnings(log, load_vehicle("dagon_provisional").thrusters.command_limit) == []
    # for the monitor's gates (1 Hz): replayed resampled to their rate, each run from its first sample
    from omegaconf import OmegaConf

    from auvjax.config import DataConfig
    from auvjax.monitor import read_log

    at_1hz = read_log(OmegaConf.create({"log": DAGON_CSV}), load_vehicle("dagon"), DataConfig())
    assert at_1hz.sample_period_s == 1.0 and at_1hz.run_ids == log.run_ids
    assert [len(r) for r in at_1hz.runs] == [int((len(r) - 1) * 0.25) + 1 for r in log.runs]
    np.testing.assert_allclose(at_1hz.runs[0].nu[1], log.runs[0].nu[4])  # (t = 1 s: a logged sample)


@pytest.mark.parametrize("vehicle, results", [("dagon", "sysid_dagon_symmetric"), ("dagon_asymmetric", "sysid")])
def test_shipped_dagon_model_reproduces_its_report_on_the_unseen_run(vehicle, results):
    report = json.load(open(os.path.join(ROOT, "experiments", "results", results, "report.json")))
    lead = report["command_lead"]["samples"]
    log = shift_commands(load_log(DAGON_CSV).select(report["runs"]["eval"]), lead)
    W = np.asarray(planar_feature_weights(to_planar(load_vehicle(vehicle))))
    nrmse, _, _ = free_simulation(W, log)
    for d in "uvr":
        assert nrmse[d] == pytest.approx(report["eval"]["nrmse_sim_30s"][d], rel=1e-3)
        # and the physical fit beats the equation-error baseline on the run it never saw
        assert nrmse[d] < report["equation_error"]["eval"]["nrmse_sim_30s"][d]
