"""The multi-context forward model: a gate selects or mixes per-context physics experts.

The experts are the planar models of the residual gate (:mod:`auvjax.gate.residual`),
identified per context from a short trajectory. Given the gate's probabilities p on
the last window, the model predicts the next window with

    ν̇ = Σ_c p_c W_c φ(ν, n)   (mixture; the model is linear in W, so mixing the
                               predictions is mixing the weights),

or with the most probable expert (``select``). It is scored on consecutive held-out
windows (the gate sees window j, the model predicts window j+1 of the same context)
against:

* ``single`` — the nominal expert alone (the one-model simulator of the paper);
* ``oracle`` — the expert of the true context.

Metrics per DOF: one-step ν̇ NRMSE (RMSE / std of the true ν̇) and the NRMSE of a
free simulation over ``horizon_s`` from the measured state with the measured
commands (RMSE / std of the true ν), through diffrax (``auvjax.sysid.simulate_windows``, one
weight matrix per window).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from auvjax.errors import GateError
from auvjax.gate.residual import Experts, regressors
from auvjax.sysid import DOF, simulate_windows_jit

VARIANTS = ("single", "mixture", "select", "oracle")


def next_window_pairs(y: np.ndarray) -> np.ndarray:
    """Indices j such that windows j and j+1 are consecutive windows of the same context."""
    return np.flatnonzero(y[:-1] == y[1:])


def evaluate_forward_model(experts: Experts, probs: np.ndarray, X: np.ndarray, y: np.ndarray, *,
                           X_true: np.ndarray | None = None, dt: float = 1.0, horizon_s: float = 30.0,
                           nominal: int = 0) -> dict[str, Any]:
    """Score the variants on windows X (n, l, f) with labels y (time-ordered within a class).

    ``probs`` (n, K) are the gate's probabilities on each window; ``X_true`` the
    noise-free windows to score against (default: X itself).
    """
    X_true = X if X_true is None else X_true
    if probs.shape != (len(X), experts.num_classes):
        raise GateError(f"probabilities must have shape ({len(X)}, {experts.num_classes}), got {probs.shape}")
    j = next_window_pairs(y)
    if len(j) == 0:
        raise GateError("no consecutive windows of one context to predict")
    if not (horizon_s > 0 and dt > 0):
        raise GateError(f"horizon_s and dt must be positive, got {horizon_s} and {dt}")
    H = int(round(horizon_s / dt)) + 1
    if H > X.shape[1]:
        raise GateError(f"horizon {horizon_s} s is longer than a window ({X.shape[1]} samples)")
    weights = {
        "single": np.broadcast_to(np.eye(experts.num_classes)[nominal], probs.shape),
        "mixture": probs,
        "select": np.eye(experts.num_classes)[probs.argmax(1)],
        "oracle": np.eye(experts.num_classes)[y],
    }
    nu, _, cmd = experts.split(X[j + 1])
    nu_t, acc_t, _ = experts.split(X_true[j + 1])
    phi = regressors(nu, cmd)  # (N, l, F)
    acc_std, nu_std = acc_t.reshape(-1, 3).std(0), nu_t.reshape(-1, 3).std(0)
    out: dict[str, Any] = {"windows": int(len(j)), "horizon_s": float(horizon_s),
                           "gate_accuracy": float((probs[j].argmax(1) == y[j]).mean())}
    for name, p in weights.items():
        W = np.einsum("nk,kdf->ndf", p[j], experts.W)  # the gate saw window j
        pred = np.einsum("nlf,ndf->nld", phi, W)
        acc_nrmse = np.sqrt(((pred - acc_t) ** 2).reshape(-1, 3).mean(0)) / acc_std
        sim = np.asarray(simulate_windows_jit(jnp.asarray(W), jnp.asarray(nu[:, 0]), jnp.asarray(cmd[:, :H]), dt=dt))
        err = sim[:, 1:] - nu_t[:, 1:H]
        sim_nrmse = np.sqrt((err ** 2).reshape(-1, 3).mean(0)) / nu_std
        if not np.isfinite(sim).all():
            sim_nrmse = np.full(3, np.inf)
        out[name] = {"nrmse_accel": dict(zip(DOF, acc_nrmse.tolist())),
                     "nrmse_sim": dict(zip(DOF, sim_nrmse.tolist())),
                     "nrmse_accel_mean": float(acc_nrmse.mean()), "nrmse_sim_mean": float(sim_nrmse.mean())}
    o = out["oracle"]
    for name in ("single", "mixture", "select"):
        out[name]["sim_vs_oracle"] = out[name]["nrmse_sim_mean"] / o["nrmse_sim_mean"] if o["nrmse_sim_mean"] else None
        out[name]["accel_vs_oracle"] = (out[name]["nrmse_accel_mean"] / o["nrmse_accel_mean"]
                                        if o["nrmse_accel_mean"] else None)
    return out
