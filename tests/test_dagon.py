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
