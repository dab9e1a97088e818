"""How far can a model of this form get on the Dagon logs? An in-sample ceiling.

    python experiments/sysid_ceiling.py [--data PATH] [--out DIR] [--steps N] [--runs 6]

The identification target (issue 3) is a 30-s free-simulation NRMSE ≤ 0.25 in u, v and r on
a run the fit never saw. This script asks the easier question: with *every* run in the fit,
the scored run included, how low can the error of ν̇ = W φ(ν, n) go? W is left free (no
mass, damping or thruster structure; the asymmetric features [n|n|, n, n², |n|] of
``auvjax.dynamics.planar_features``), started from least squares on the logged
accelerations (``auvjax.sysid.fit_linear_regression``), and fitted by Adam through the same diffrax solve as
``auvjax.sysid`` on 20-s windows, with the same command lead. A run whose in-sample error
stays above the target cannot reach it out of sample with any model of this form: what is
left is in the logs (forces the log does not record), not in the fit.

``--runs K [K ...]`` fits those runs only (and scores them): ``--runs 6`` is the best a W of
this form reaches on run 6 when it is fitted to run 6 alone, where the other runs cannot pull it
elsewhere.

``--command-lag-s TAU`` asks whether the thrusters' own dynamics are what is missing: the
features then see each command through a first-order lag (time constant TAU, a motor
reaching its set speed), filtered causally along each run from its first sample.

Writes ``ceiling.json`` (default ``experiments/results/sysid_ceiling/``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from auvjax.logs import Log, Run, load_log
from auvjax.sysid import DOF, fit_linear_regression, free_simulation, make_windows, shift_commands, simulate_windows
from auvjax.vehicle import CONF_DIR

ROOT = CONF_DIR.parent
TARGET = 0.25


def lag_commands(log: Log, tau_s: float) -> Log:
    """Each run's commands through a first-order lag of time constant ``tau_s`` (exact for
    a command held over each sample interval), started at the run's first command; 0 returns the log."""
    if tau_s <= 0:
        return log
    a = 1.0 - np.exp(-log.sample_period_s / tau_s)
    runs = []
    for r in log.runs:
        y = np.empty_like(r.cmd)
        y[0] = r.cmd[0]
        for k in range(1, len(y)):
            y[k] = y[k - 1] + a * (r.cmd[k] - y[k - 1])
        runs.append(Run(r.run_id, r.t, r.nu, y, r.nu_dot))
    return Log(tuple(runs), log.source, log.sample_period_s, log.command_columns)


def fit_free_W(log, W0: np.ndarray, steps: int, lr: float) -> tuple[np.ndarray, list[float]]:
    win = make_windows(log, 20.0, 5.0)
    nu, cmd = jnp.asarray(win.nu), jnp.asarray(win.cmd)
    scale = jnp.asarray(log.concat("nu").std(axis=0))
    s = jnp.asarray(np.abs(W0) + 1e-3)  # Adam on W / s: every entry moves on its own scale

    def loss(p):
        sim = simulate_windows(p * s, nu[:, 0], cmd, win.dt)
        return jnp.mean(((sim[:, 1:] - nu[:, 1:]) / scale) ** 2)

    opt = optax.apply_if_finite(optax.adam(optax.cosine_decay_schedule(lr, steps, 0.05)), 20)

    @jax.jit
    def step(p, state):
        value, grad = jax.value_and_grad(loss)(p)
        updates, state = opt.update(grad, state, p)
        return optax.apply_updates(p, updates), state, value

    p = jnp.asarray(W0) / s
    state = opt.init(p)
    history = []
    for _ in tqdm(range(steps), desc="free-W simulation-error fit"):
        p, state, value = step(p, state)
        history.append(float(value))
    return np.asarray(p * s), history


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared/data/dagon/dagon_runs.csv"))
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/sysid_ceiling")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--command-lead", type=int, default=2, help="samples (the identification's choice)")
    ap.add_argument("--command-lag-s", type=float, default=0.0, help="first-order lag of the commands, s")
    ap.add_argument("--runs", type=int, nargs="+", default=None, help="fit (and score) these runs only")
    args = ap.parse_args()

    jax.config.update("jax_enable_x64", True)
    log = lag_commands(shift_commands(load_log(Path(args.data)), args.command_lead), args.command_lag_s)
    if args.runs:
        log = log.select(args.runs)
    t0 = time.perf_counter()
    W0 = fit_linear_regression(log, asymmetric=True)
    W, history = fit_free_W(log, W0, args.steps, args.lr)
    runs = {}
    for k in log.run_ids:
        one = log.select([k])
        runs[k] = {"least_squares": free_simulation(W0, one)[0], "simulation_error": free_simulation(W, one)[0]}
        print(f"run {k}: least squares " + "/".join(f"{runs[k]['least_squares'][d]:.3f}" for d in DOF)
              + "   simulation error " + "/".join(f"{runs[k]['simulation_error'][d]:.3f}" for d in DOF))
    below = {k: all(v["simulation_error"][d] <= TARGET for d in DOF) for k, v in runs.items()}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ceiling.json").write_text(json.dumps({
        "data": str(args.data), "target": TARGET, "command_lead_samples": args.command_lead,
        "command_lag_s": args.command_lag_s,
        "features": "planar_features(asymmetric=True), W free (3 x 30)", "fit_runs": log.run_ids,
        "steps": args.steps, "lr": args.lr, "final_train_loss": history[-1],
        "seconds": time.perf_counter() - t0, "runs": runs, "all_dof_within_target": below,
        "date": time.strftime("%Y-%m-%d")}, indent=1))
    print(f"runs with u, v and r all <= {TARGET} in sample: {[k for k, ok in below.items() if ok]}")


if __name__ == "__main__":
    main()
