"""Does averaging identifications that differ in their early-stopping run help on run 6?

    python experiments/sysid_bagging.py [--data PATH] [--out DIR] [--val-runs 1 2 3 4 5]

The default identification fits runs 1-4 and early-stops on run 5. The leave-one-run-out
table in the README shows that where it stops, and so which model it returns, moves a lot
with the runs it is given. This script fits the same model (``conf/sysid/default.yaml``)
once per early-stopping run K of ``--val-runs``, each on the other fit runs (1-5 without K),
with the command lead fixed at 2 samples (what ``auto`` picks) so that every member sees the
same features, and without the Levenberg-Marquardt refinement. It then averages the members'
feature weights W (ν̇ = W φ(ν, n)) and scores the average, like each member, by the 30-s
free-simulation NRMSE on run 6, which no member saw. The average of W is not a physical
vehicle (it is not M⁻¹ of an average M); this only asks whether bagging is worth building.

Writes ``bagging.json`` (default ``experiments/results/sysid_bagging/``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

# As python -m auvjax.identify does (see there): equinox's checks of diffrax's inputs are host
# callbacks, and JAX keeps no program with one in its persistent compilation cache.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import numpy as np
from omegaconf import OmegaConf

import auvjax
from auvjax.config import structured
from auvjax.logs import load_log
from auvjax.sysid import SysIdConfig, identify, shift_commands, split_metrics
from auvjax.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
LEAD = 2  # samples; what command_lead=auto chooses on these logs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "dagon" / "dagon_runs.csv"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "sysid_bagging"))
    ap.add_argument("--val-runs", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    args = ap.parse_args()
    auvjax.enable_compilation_cache()
    base = OmegaConf.load(ROOT / "conf" / "sysid" / "default.yaml")
    fit_runs = list(base.fit_runs)
    result = {"data": args.data, "fit_runs": fit_runs, "eval_runs": list(base.eval_runs), "command_lead": LEAD,
              "refine": "none", "members": {}}
    log = load_log(args.data, sample_period_s=float(base.sample_period_s))
    prior = load_vehicle(base.prior)
    Ws = []
    for k in args.val_runs:
        cfg = structured(SysIdConfig, OmegaConf.merge(base, {"val_runs": [k], "command_lead": LEAD, "refine": "none",
                                                             "progress": False}), "sysid")
        t0 = time.perf_counter()
        res = identify(log, prior, cfg)
        Ws.append(res.W)
        member = result["members"][str(k)] = {
            "val_runs": [k], "eval": res.report["eval"]["nrmse_sim_30s"], "train": res.report["train"]["nrmse_sim_30s"],
            "steps": res.report["timing"]["steps"], "seconds": time.perf_counter() - t0}
        print(f"early stopping on run {k}: run 6 {member['eval']}", flush=True)
    fit_log = shift_commands(log.select(fit_runs), LEAD)
    (m_fit, m_eval), = split_metrics([np.mean(Ws, axis=0)], [fit_log, res.eval_log])[0]  # eval_log: shifted
    result["mean_W"] = {"fit_runs": m_fit["nrmse_sim_30s"], "eval": m_eval["nrmse_sim_30s"]}
    print(f"mean W: run 6 {result['mean_W']['eval']}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bagging.json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
