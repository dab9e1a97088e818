"""Does a disturbance force estimated from the recent past close the run-6 gap?

    python experiments/sysid_disturbance_observer.py [--data PATH] [--vehicle dagon_asymmetric]
        [--obs-s 0 5 10 15 30 60] [--out DIR]

The README's ceiling analysis ends on the hypothesis that the logs miss a slowly varying
force (currents, the tether, the vertical thrusters) which a disturbance state could capture.
This script tests the simplest causal form of it with the shipped identification: before each
30-s free-simulation window (the metric's windows, restarted every 15 s), the constant
acceleration b is the mean equation-error residual ν̇_logged - W φ(ν, n) over the ``T_obs``
seconds before the window's start (only the past; the first window of a run has none, b = 0),
and the window is simulated with ν̇ = W φ(ν, n) + b. ``T_obs = 0`` is the plain metric and must
reproduce ``report.json``. Also reported: the residual's autocorrelation at a 10-s lag, which a
disturbance worth estimating would need to be well above zero.

The vehicle was fitted on runs 1-5 (in sample); run 6 is the one it never saw.
Writes ``observer.json`` (default ``experiments/results/sysid_disturbance_observer/``).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

# As python -m auvjax.identify does (see there): equinox's checks of diffrax's inputs are host
# callbacks, and JAX keeps no program with one in its persistent compilation cache.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax.numpy as jnp
import numpy as np

import auvjax
from auvjax.dynamics import is_asymmetric, planar_feature_weights, planar_features
from auvjax.logs import load_log
from auvjax.sysid import DOF, make_windows, shift_commands, simulate_windows_jit, window_nrmse
from auvjax.vehicle import load_vehicle, to_planar

ROOT = Path(__file__).resolve().parents[1]
LEAD = 2  # samples; what command_lead=auto chose for the shipped fit
LAG_S = 10.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "dagon" / "dagon_runs.csv"))
    ap.add_argument("--vehicle", default="dagon_asymmetric")
    ap.add_argument("--obs-s", type=float, nargs="+", default=[0, 5, 10, 15, 30, 60])
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "sysid_disturbance_observer"))
    args = ap.parse_args()
    auvjax.enable_compilation_cache()
    log = shift_commands(load_log(args.data), LEAD)
    W = np.asarray(planar_feature_weights(to_planar(load_vehicle(args.vehicle))))
    asym = is_asymmetric(W, len(log.command_columns))
    result = {"data": args.data, "vehicle": args.vehicle, "command_lead": LEAD, "window_s": 30.0,
              "restart_s": 15.0, "residual_autocorr_lag_s": LAG_S, "runs": {}}
    for run in log.runs:
        one = log.select([run.run_id])
        dt = one.sample_period_s
        phi = np.asarray(planar_features(run.nu.T, run.cmd.T, asym)).T
        resid = run.nu_dot - phi @ W.T  # (T, 3) equation-error residual
        lag = int(round(LAG_S / dt))
        win = make_windows(one, 30.0, 15.0)
        std = run.nu.std(axis=0)
        row = {"autocorr": {d: float(np.corrcoef(resid[:-lag, i], resid[lag:, i])[0, 1]) for i, d in enumerate(DOF)},
               "nrmse_sim_30s": {}}
        for t_obs in args.obs_s:
            n = int(round(t_obs / dt))
            b = np.zeros((len(win.start), 3))
            for k, s in enumerate(win.start):
                if n and s > 0:
                    b[k] = resid[max(0, s - n):s].mean(axis=0)
            sim = simulate_windows_jit(jnp.asarray(W), jnp.asarray(win.nu[:, 0]), jnp.asarray(win.cmd), dt,
                                       bias=jnp.asarray(b))
            row["nrmse_sim_30s"][str(t_obs)] = window_nrmse(np.asarray(sim), win.nu, std)
        result["runs"][str(run.run_id)] = row
        cells = "  ".join(f"{t:g}s " + "/".join(f"{v:.3f}" for v in row["nrmse_sim_30s"][str(t)].values())
                          for t in args.obs_s)
        ac = "/".join(f"{v:+.2f}" for v in row["autocorr"].values())
        print(f"run {run.run_id}: autocorr({LAG_S:g} s) {ac}  {cells}", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "observer.json").write_text(json.dumps(result, indent=2))
    print(f"wrote {out / 'observer.json'}")


if __name__ == "__main__":
    main()
