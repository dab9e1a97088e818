"""System identification of the planar model from logs: equation error and simulation error.

Parametrisation (unconstrained reals θ -> :class:`~auvjax.vehicle.PlanarVehicle`):

* M = L Lᵀ with L lower-triangular and a positive diagonal (exp), so M is symmetric
  positive definite by construction. L₀₀ = √M₀₀ is fixed to the prior's M₀₀
  (surge mass + added mass): forces, M and damping can all be scaled by one factor
  without changing ν̇, and fixing one mass entry makes the problem well posed.
* Quadratic damping ``"coupled"``: D_i = B_i B_iᵀ (full PSD), or ``"diagonal"``:
  D_i = d_i e_i e_iᵀ with d_i = softplus(·) ≥ 0. Both are dissipative by construction.
* Linear damping ``"full"`` (L_d L_dᵀ), ``"diagonal"`` (softplus) or ``"none"``.
* Thrusters: signed k_quad and/or k_lin per thruster (``thruster_terms``), lever arm
  ℓ_j (the N moment per N of thrust), and optionally the thrust direction angle α_j;
  allocation column j = [cos α_j, sin α_j, ℓ_j]. With ``thrust_asymmetry`` each
  thruster also has reverse coefficients for negative commands (a propeller pushes
  less backwards than forwards; :class:`~auvjax.vehicle.Thrusters`).

Estimators:

1. :func:`fit_equation_error` — least squares on the logged accelerations
   (Levenberg–Marquardt, optimistix). Fast; it initialises the next one and is a
   baseline.
2. :func:`fit_simulation_error` — multiple shooting: windows of ``window_s`` start
   from the measured state, commands are linearly interpolated between samples
   (``diffrax.LinearInterpolation``), all windows are stacked into one diffrax solve,
   and optax Adam descends the normalised velocity error, with early stopping on
   held-out runs; then optionally Levenberg–Marquardt (optimistix, forward-mode
   through diffrax) or L-BFGS, kept only if the held-out loss improves. Non-finite losses or gradients (a step that
   made a window diverge) are skipped by ``optax.apply_if_finite``, so parameters
   never become NaN. The loss is a pytree of the windows (:class:`ShootingLoss`), an
   argument of the compiled programs, which therefore serve every fit of the same shapes.
3. :func:`fit_linear_regression` — the unconstrained baseline: ordinary least squares
   of ν̇ on the physical features φ(ν, n) (:func:`~auvjax.dynamics.planar_features`).

The dynamics are the project's own (:func:`~auvjax.dynamics.planar_feature_weights`,
the same functions the simulator uses): nothing is re-implemented here.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
from tqdm.auto import tqdm

from auvjax.dynamics import is_asymmetric, planar_feature_weights, planar_features
from auvjax.errors import ConfigError, LogError
from auvjax.files import read_pickle, write_pickle_atomic
from auvjax.logs import Log, Run, unit_warnings
from auvjax.vehicle import (PLANAR_DOF, PlanarVehicle, Thrusters, Vehicle, command_names, planar_inert,
                            select_thrusters, to_planar)

logger = logging.getLogger("auvjax")  # (log: the Log argument of the functions below)

DOF = ("u", "v", "r")


@dataclass
class SysIdConfig:
    """Settings of an identification (the ``sysid`` config group). Times in s."""

    data: str = "../shared/data/dagon/dagon_runs.csv"
    eval_data: str | None = None  # evaluate on another log (default: eval_runs of data)
    fit_runs: list[int] | None = field(default_factory=lambda: [1, 2, 3, 4, 5])
    eval_runs: list[int] | None = field(default_factory=lambda: [6])
    val_runs: list[int] | None = None  # early-stopping runs, taken out of fit_runs; None: the last fit run
    sample_period_s: float = 0.25
    # the logs' own column names, by auvjax's (u v r, udot vdot rdot, the thrusters' names, run, t)
    columns: dict[str, str] | None = None
    prior: str = "dagon_provisional"  # vehicle giving M00, initial values and non-planar terms
    name: str = "dagon"
    damping: str = "coupled"  # coupled | diagonal
    linear_damping: str = "full"  # full | diagonal | none
    thruster_terms: str = "both"  # quad | lin | both
    thrust_asymmetry: bool = True  # own coefficients for negative commands
    fit_directions: bool = True
    command_lead: Any = "auto"  # samples the logged commands lead the motion: an int, or "auto"
    max_command_lead: int = 8  # largest lead "auto" tries
    window_s: float = 20.0
    window_stride_s: float = 5.0
    substeps: int = 1  # RK steps per log sample in the windowed solves
    steps: int = 1500  # Adam steps of the simulation-error fit
    eq_weight: float = 0.0  # weight of the equation-error loss added to the simulation-error loss
    learning_rate: float = 0.02
    refine: str = "lm"  # after Adam: lm (Levenberg–Marquardt) | lbfgs | none; kept only if val improves
    refine_steps: int = 20
    eval_every: int = 10
    patience: int = 30  # evaluations without validation improvement
    eq_steps: int = 100  # Levenberg–Marquardt iterations of the equation-error fit
    seed: int = 0
    progress: bool = True

    def validate(self) -> SysIdConfig:
        choices = {"damping": ("coupled", "diagonal"), "linear_damping": ("full", "diagonal", "none"),
                   "thruster_terms": ("quad", "lin", "both"), "refine": ("lm", "lbfgs", "none")}
        for key, valid in choices.items():
            if getattr(self, key) not in valid:
                raise ConfigError(f"sysid.{key} = {getattr(self, key)!r}; valid: {list(valid)}")
        for key in ("sample_period_s", "window_s", "window_stride_s", "learning_rate"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"sysid.{key} must be positive, got {getattr(self, key)}")
        if not self.eq_weight >= 0:
            raise ConfigError(f"sysid.eq_weight must be >= 0, got {self.eq_weight}")
        if self.command_lead != "auto" and not (isinstance(self.command_lead, int) and self.command_lead >= 0):
            raise ConfigError(f"sysid.command_lead must be 'auto' or an integer >= 0, got {self.command_lead!r}")
        for key in ("substeps", "eval_every", "patience"):
            if getattr(self, key) < 1:
                raise ConfigError(f"sysid.{key} must be >= 1, got {getattr(self, key)}")
        for key in ("steps", "refine_steps", "eq_steps", "max_command_lead"):
            if getattr(self, key) < 0:
                raise ConfigError(f"sysid.{key} must be >= 0, got {getattr(self, key)}")
        return self


# ------------------------------------------------------------------ parametrisation


def _softplus_inv(y):
    y = np.maximum(np.asarray(y, float), 1e-9)
    return y + np.log(-np.expm1(-y))


def _sym_sqrt(A):
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    return V @ np.diag(np.sqrt(np.maximum(w, 1e-12))) @ V.T


def _tril_params(A):
    """Unconstrained entries of L with A = L Lᵀ: log-diagonal and strict lower part."""
    L = np.linalg.cholesky(0.5 * (A + A.T) + 1e-9 * np.eye(A.shape[0]))
    return {"log_diag": np.log(np.diag(L)), "lower": L[np.tril_indices(A.shape[0], -1)]}


def _tril(p, n, fixed00=None):
    L = jnp.zeros((n, n))
    L = L.at[np.tril_indices(n, -1)].set(p["lower"])
    diag = jnp.exp(p["log_diag"])
    if fixed00 is not None:
        diag = diag.at[0].set(fixed00)
    return L + jnp.diag(diag)


@dataclass(frozen=True)
class Parametrisation:
    """Maps unconstrained θ to planar parameters (see the module docstring)."""

    M00: float
    damping: str
    linear_damping: str
    thruster_terms: str
    asymmetric: bool
    fit_directions: bool
    directions: tuple[float, ...]  # fixed α_j when not fitted
    command_limit: tuple[float, ...]

    def init(self, prior: PlanarVehicle) -> dict[str, Any]:
        """θ whose vehicle equals ``prior`` (up to the chosen structure)."""
        M = np.asarray(prior.M)
        D = np.asarray(prior.D)
        th: dict[str, Any] = {"M": _tril_params(M)}
        if self.damping == "coupled":
            th["B"] = np.stack([_sym_sqrt(D[i]) for i in range(3)])
        else:
            th["d"] = _softplus_inv([D[i, i, i] for i in range(3)])
        if self.linear_damping == "full":
            th["L_lin"] = _tril_params(np.asarray(prior.D_lin) + 1e-6 * np.eye(3))
        elif self.linear_damping == "diagonal":
            th["d_lin"] = _softplus_inv(np.diag(np.asarray(prior.D_lin)))
        A = np.asarray(prior.thrusters.allocation)
        th["lever"] = A[2].copy()
        if self.fit_directions:
            th["alpha"] = np.arctan2(A[1], A[0])
        kq, kl = np.asarray(prior.thrusters.k_quad), np.asarray(prior.thrusters.k_lin)
        if self.thruster_terms in ("quad", "both"):
            th["k_quad"] = kq.copy()
        if self.thruster_terms in ("lin", "both"):
            # a linear term of similar size to the quadratic at a third of full command
            th["k_lin"] = kl + (kq * np.asarray(self.command_limit) / 3.0 if self.thruster_terms == "lin" else 0.0)
        if self.asymmetric:  # reverse curves start as the prior's (its forward one if symmetric)
            t = prior.thrusters
            for key, rev in (("k_quad", t.k_quad_reverse), ("k_lin", t.k_lin_reverse)):
                if key in th:
                    th[key + "_reverse"] = th[key] if rev is None else np.asarray(rev).copy()
        return jax.tree.map(jnp.asarray, th)

    def vehicle(self, th: dict[str, Any]) -> PlanarVehicle:
        Lm = _tril(th["M"], 3, fixed00=np.sqrt(self.M00))
        M = Lm @ Lm.T
        if self.damping == "coupled":
            D = jnp.einsum("ijk,ilk->ijl", th["B"], th["B"])
        else:
            D = jnp.zeros((3, 3, 3)).at[jnp.arange(3), jnp.arange(3), jnp.arange(3)].set(
                jax.nn.softplus(th["d"]))
        if self.linear_damping == "full":
            Ll = _tril(th["L_lin"], 3)
            D_lin = Ll @ Ll.T
        elif self.linear_damping == "diagonal":
            D_lin = jnp.diag(jax.nn.softplus(th["d_lin"]))
        else:
            D_lin = jnp.zeros((3, 3))
        alpha = th["alpha"] if self.fit_directions else jnp.asarray(self.directions)
        n = alpha.shape[0]
        allocation = jnp.stack([jnp.cos(alpha), jnp.sin(alpha), th["lever"]])
        thrusters = Thrusters(
            allocation=allocation,
            k_quad=th.get("k_quad", jnp.zeros(n)),
            k_lin=th.get("k_lin", jnp.zeros(n)),
            gain=jnp.ones(n),
            command_limit=jnp.asarray(self.command_limit),
        )
        if self.asymmetric:
            thrusters = thrusters.replace(k_quad_reverse=th.get("k_quad_reverse", jnp.zeros(n)),
                                          k_lin_reverse=th.get("k_lin_reverse", jnp.zeros(n)))
        return PlanarVehicle(M=M, D=D, D_lin=D_lin, thrusters=thrusters)

    def weights(self, th: dict[str, Any]) -> jax.Array:
        """The regressor weights W (3, f) of the parametrised vehicle (ν̇ = W φ(ν, n))."""
        return planar_feature_weights(self.vehicle(th))


@functools.partial(jax.jit, static_argnames="param")
def vehicle_of(th, param: Parametrisation) -> PlanarVehicle:
    """``param.vehicle(θ)`` as one compiled program. Run eagerly, its ~300 small operations
    each compile once a process, about 4 s of an identification."""
    return param.vehicle(th)


# the regressor weights W (3, f) of a planar vehicle, compiled (see vehicle_of)
feature_weights_jit = jax.jit(planar_feature_weights)


def make_parametrisation(cfg: SysIdConfig, prior: PlanarVehicle) -> Parametrisation:
    A = np.asarray(prior.thrusters.allocation)
    return Parametrisation(
        M00=float(prior.M[0, 0]), damping=cfg.damping, linear_damping=cfg.linear_damping,
        thruster_terms=cfg.thruster_terms, asymmetric=bool(cfg.thrust_asymmetry), fit_directions=cfg.fit_directions,
        directions=tuple(float(a) for a in np.arctan2(A[1], A[0])),
        command_limit=tuple(float(x) for x in np.asarray(prior.thrusters.command_limit)),
    )


def embed_planar(planar: PlanarVehicle, prior: Vehicle, name: str, thrusters: Sequence[int] | None = None) -> Vehicle:
    """A 6-DOF vehicle whose planar restriction is ``planar``; heave, roll and pitch from ``prior``.

    Couplings between the plane and heave/roll/pitch are dropped, so the result is
    symmetric positive definite and :func:`~auvjax.vehicle.to_planar` returns ``planar``.
    ``thrusters``: the prior's thrusters that ``planar``'s are, in order (default: all); the
    others (a vertical thruster's, which push nothing in the plane) are the prior's as they are.
    A fitted thruster that is horizontal in the prior keeps its mounting height (the roll and
    pitch moments of its thrust); an inclined one keeps only its planar terms.
    """
    P = np.asarray(PLANAR_DOF)
    other = np.setdiff1d(np.arange(6), P)
    M = np.zeros((6, 6))
    M[np.ix_(other, other)] = np.asarray(prior.M)[np.ix_(other, other)]
    M[np.ix_(P, P)] = np.asarray(planar.M)
    D = np.zeros((6, 6, 6))
    Dp = np.asarray(prior.D)
    for i in other:
        D[i][np.ix_(other, other)] = Dp[i][np.ix_(other, other)]
    for a, i in enumerate(P):
        D[i][np.ix_(P, P)] = np.asarray(planar.D)[a]
    D_lin = np.zeros((6, 6))
    D_lin[np.ix_(other, other)] = np.asarray(prior.D_lin)[np.ix_(other, other)]
    D_lin[np.ix_(P, P)] = np.asarray(planar.D_lin)
    t, tp = planar.thrusters, prior.thrusters
    idx = np.arange(tp.num_thrusters) if thrusters is None else np.asarray(thrusters, int)
    kept = np.setdiff1d(np.arange(tp.num_thrusters), idx)  # the prior's own
    A_fit = np.zeros((6, t.num_thrusters))
    A_fit[P] = np.asarray(t.allocation)
    norm = np.linalg.norm(A_fit[:2], axis=0)
    # keep the allocation exact: unit direction in the plane, moment N scaled with it
    A_prior = np.asarray(tp.allocation)
    A = A_prior.copy()
    A[:, idx] = A_fit / norm
    # a horizontal thruster keeps its mounting height z: the roll and pitch moments of its thrust
    # (with e_z = 0, r × e = (-z e_y, z e_x, ·); any line of action of it is such a pair)
    for j in idx:
        e, m = A_prior[:3, j], A_prior[3:, j]
        z = (m[1] * e[0] - m[0] * e[1]) / (e[0] ** 2 + e[1] ** 2) if e[2] == 0 else 0.0
        if z != 0:  # (z = 0 leaves the rows as they were, signs of zero included)
            A[3, j], A[4, j] = -z * A[1, j], z * A[0, j]
    # reverse curves where the fit has them, or where a kept thruster of an asymmetric prior does
    asymmetric = t.asymmetric or (tp.asymmetric and kept.size > 0)

    def merged(fit, own):  # the fitted thrusters' coefficients (scaled with A) among the prior's
        out = np.array(own, float)
        out[idx] = np.asarray(fit) * norm
        return jnp.asarray(out)

    reverse = lambda k, kr: kr if kr is not None else k  # noqa: E731  (a symmetric curve's reverse)
    out = Thrusters(
        allocation=jnp.asarray(A), k_quad=merged(t.k_quad, tp.k_quad), k_lin=merged(t.k_lin, tp.k_lin),
        gain=jnp.ones_like(tp.gain), command_limit=tp.command_limit,
        k_quad_reverse=merged(reverse(t.k_quad, t.k_quad_reverse), reverse(tp.k_quad, tp.k_quad_reverse))
        if asymmetric else None,
        k_lin_reverse=merged(reverse(t.k_lin, t.k_lin_reverse), reverse(tp.k_lin, tp.k_lin_reverse))
        if asymmetric else None,
    )
    return Vehicle(M=jnp.asarray(M), D=jnp.asarray(D), D_lin=jnp.asarray(D_lin), W=prior.W, B=prior.B,
                   r_g=prior.r_g, r_b=prior.r_b, thrusters=out, name=name,
                   thruster_names=prior.thruster_names)


# ------------------------------------------------------------------ data preparation


@dataclass(frozen=True)
class Windows:
    """Multiple-shooting windows cut from the runs of a log.

    Attributes:
        nu: (N, W+1, 3) measured velocities over each window.
        cmd: (N, W+1, n) commands at the window's samples.
        run: (N,) run id of each window.
        start: (N,) index of the window's first sample in its run.
        dt: sample period, s.
    """

    nu: np.ndarray
    cmd: np.ndarray
    run: np.ndarray
    start: np.ndarray
    dt: float


def make_windows(log: Log, window_s: float, stride_s: float) -> Windows:
    """Windows of ``window_s`` every ``stride_s`` inside each run (never across a boundary)."""
    dt = log.sample_period_s
    W = max(1, int(round(window_s / dt)))
    S = max(1, int(round(stride_s / dt)))
    nus, cmds, runs, starts = [], [], [], []
    for r in log.runs:
        for s in range(0, len(r) - W, S):
            nus.append(r.nu[s:s + W + 1])
            cmds.append(r.cmd[s:s + W + 1])
            runs.append(r.run_id)
            starts.append(s)
    if not nus:
        raise LogError(f"{log.source}: runs {log.run_ids} are all shorter than one {window_s} s window")
    return Windows(np.stack(nus), np.stack(cmds), np.asarray(runs), np.asarray(starts), dt)


def _accel_targets(log: Log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ν, n, ν̇) samples: logged accelerations, or central differences inside each run."""
    nus, cmds, accs = [], [], []
    for r in log.runs:
        if r.nu_dot is not None:
            nus.append(r.nu), cmds.append(r.cmd), accs.append(r.nu_dot)
        else:
            acc = (r.nu[2:] - r.nu[:-2]) / (r.t[2:] - r.t[:-2])[:, None]
            nus.append(r.nu[1:-1]), cmds.append(r.cmd[1:-1]), accs.append(acc)
    return np.concatenate(nus), np.concatenate(cmds), np.concatenate(accs)


def _feature_targets(log: Log, asymmetric: bool) -> tuple[np.ndarray, np.ndarray]:
    """φ(ν, n) at every sample (T, f) and the acceleration targets (T, 3) of :func:`_accel_targets`.

    In NumPy: eager jax.numpy would compile every operation again for each new log length."""
    nu, cmd, acc = _accel_targets(log)
    return np.ascontiguousarray(planar_features(nu.T, cmd.T, asymmetric).T), acc


def shift_commands(log: Log, lead: int) -> Log:
    """The log with each run's commands advanced by ``lead`` samples (run ends trimmed).

    In the Dagon logs the motion responds to the command logged ~0.5 s later (a
    timestamp offset between the command and navigation channels); pairing ν(t) with
    n(t + lead·Δt) removes it. Runs are shifted separately, never across a boundary.
    """
    if lead == 0:
        return log
    runs = []
    for r in log.runs:
        if len(r) <= lead + 1:
            raise LogError(f"{log.source}: run {r.run_id} is too short for a command lead of {lead}")
        runs.append(Run(r.run_id, r.t[:-lead], r.nu[:-lead], r.cmd[lead:],
                        None if r.nu_dot is None else r.nu_dot[:-lead]))
    return Log(tuple(runs), log.source, log.sample_period_s, log.command_columns)


def choose_command_lead(train: Log, val: Log, max_lead: int) -> tuple[int, dict[int, float]]:
    """The lead (samples) whose linear-regression acceleration fit is best on ``val`` (its
    logged accelerations, or central differences of its velocities where it has none)."""
    scores = {}
    for lead in range(max_lead + 1):
        W = fit_linear_regression(shift_commands(train, lead))
        scores[lead] = float(np.mean(list(nrmse_accel(W, shift_commands(val, lead)).values())))
    return min(scores, key=scores.get), scores


# ------------------------------------------------------------------ simulation of windows


def simulate_windows(W_feat, nu0, cmd, dt: float, substeps: int = 1, forward_mode: bool = False, bias=None):
    """Free simulations ν̇ = W φ(ν, n(t)) (+ b) of many windows through diffrax.

    All windows are one ODE whose state is (3, N): the windows sit on the trailing axis,
    where :func:`planar_features` keeps each feature a contiguous row. One solve of the
    stacked system runs the step loop once; a ``vmap`` of N solves batches the loop's
    control flow too (3.7x the time per gradient on the 291 Dagon training windows).

    Args:
        W_feat: (3, f) regressor weights of the model, or (N, 3, f): one model per window.
        nu0: (N, 3) initial velocities.
        cmd: (N, K, n) commands at the K window samples (linearly interpolated between).
        dt: sample period, s.
        forward_mode: differentiate in forward mode (``diffrax.ForwardMode``), as
            Levenberg–Marquardt's Jacobian-vector products need; reverse mode otherwise.
        bias: optional (N, 3) constant acceleration added in each window, m/s² and rad/s²
            (a disturbance estimate; None leaves the traced model as it is).
    Returns:
        (N, K, 3) simulated velocities at the samples (the first is ``nu0``).
    """
    per_window = W_feat.ndim == 3
    if per_window and W_feat.shape[0] != nu0.shape[0]:
        raise ValueError(f"one weight matrix per window: W has {W_feat.shape[0]}, for {nu0.shape[0]} windows")
    K = cmd.shape[1]
    ts = jnp.arange(K) * dt
    asymmetric = is_asymmetric(W_feat[0] if per_window else W_feat, cmd.shape[2])
    n_of_t = diffrax.LinearInterpolation(ts=ts, ys=jnp.transpose(cmd, (1, 2, 0)))  # (K, n, N)
    b = None if bias is None else jnp.transpose(bias)

    def field(t, y, args):
        phi = planar_features(y, n_of_t.evaluate(t), asymmetric)  # (f, N)
        nu_dot = jnp.einsum("naf,fn->an", W_feat, phi) if per_window else W_feat @ phi
        return nu_dot if b is None else nu_dot + b

    steps = (K - 1) * substeps + 1
    # every step checkpointed: the state is small, and the backward pass recomputes nothing
    # (1.4x faster than diffrax's default of about log2(steps) checkpoints)
    sol = diffrax.diffeqsolve(diffrax.ODETerm(field), diffrax.Tsit5(), t0=0.0, t1=ts[-1], dt0=dt / substeps,
                              y0=jnp.transpose(nu0), saveat=diffrax.SaveAt(ts=ts),
                              stepsize_controller=diffrax.ConstantStepSize(), max_steps=steps,
                              adjoint=diffrax.ForwardMode() if forward_mode else
                              diffrax.RecursiveCheckpointAdjoint(checkpoints=steps))
    return jnp.transpose(sol.ys, (2, 0, 1))


simulate_windows_jit = jax.jit(simulate_windows, static_argnames=("dt", "substeps", "forward_mode"))


@functools.partial(jax.tree_util.register_dataclass, data_fields=["Phi", "acc", "scale"], meta_fields=["param"])
@dataclass(frozen=True)
class EquationError:
    """θ -> the model's ν̇ minus the logged accelerations, over their std: (3 T,).

    A pytree of its arrays (``param`` static), so compiled fits take it as an argument:
    another log of the same length reuses their programs.

    Attributes:
        Phi: (T, f) physical features φ(ν, n) at the log's samples.
        acc: (T, 3) logged (or differenced) accelerations, m/s² and rad/s².
        scale: (3,) their std.
        param: the parametrisation θ is read with.
    """

    Phi: jax.Array
    acc: jax.Array
    scale: jax.Array
    param: Parametrisation

    def __call__(self, th) -> jax.Array:
        return ((self.Phi @ self.param.weights(th).T - self.acc) / self.scale).reshape(-1)

    residuals = __call__  # what Levenberg–Marquardt minimises (as ShootingLoss.residuals)


@functools.partial(jax.tree_util.register_dataclass, data_fields=["nu", "cmd", "scale", "eq", "eq_weight"],
                   meta_fields=["param", "dt", "substeps"])
@dataclass(frozen=True)
class ShootingLoss:
    """The multiple-shooting loss of :func:`fit_simulation_error` and what it is computed from.

    A pytree whose arrays are the windows (``param``, ``dt`` and ``substeps`` static): the
    compiled Adam step, validation loss and Levenberg–Marquardt residuals take it as an
    argument, so a fit of other windows of the same shapes (a resumed fit, a sweep's next
    job in the same process) runs the programs already compiled, which hold no data.

    Attributes:
        nu: (N, W+1, 3) measured velocities of the windows.
        cmd: (N, W+1, n) commands at their samples.
        scale: (3,) the velocity scale the errors are divided by.
        eq: the :class:`EquationError` term, or None.
        eq_weight: its weight (a scalar; 0 without one).
    """

    nu: jax.Array
    cmd: jax.Array
    scale: jax.Array
    eq: EquationError | None
    eq_weight: jax.Array
    param: Parametrisation
    dt: float
    substeps: int

    @classmethod
    def of(cls, win: Windows, param: Parametrisation, scale, substeps: int,
           eq: EquationError | None = None, eq_weight: float = 0.0) -> ShootingLoss:
        return cls(jnp.asarray(win.nu), jnp.asarray(win.cmd), jnp.asarray(scale), eq,
                   jnp.asarray(float(eq_weight) if eq is not None else 0.0), param, float(win.dt), int(substeps))

    def simulate(self, th, forward_mode: bool = False) -> jax.Array:
        return simulate_windows(self.param.weights(th), self.nu[:, 0], self.cmd, self.dt, self.substeps,
                                forward_mode=forward_mode)

    def simulation_error(self, th) -> jax.Array:
        """Mean squared normalised velocity error of the windows' free simulations."""
        return jnp.mean(((self.simulate(th)[:, 1:] - self.nu[:, 1:]) / self.scale) ** 2)

    def __call__(self, th) -> jax.Array:
        """The training loss: the simulation error (+ eq_weight × the mean squared equation error)."""
        value = self.simulation_error(th)
        return value if self.eq is None else value + self.eq_weight * jnp.mean(self.eq(th) ** 2)

    def residuals(self, th) -> jax.Array:
        """Residuals whose ½‖r‖² the Levenberg–Marquardt refinement minimises (forward mode
        through the solve); ‖r‖² is the training loss when there is an equation-error term."""
        r = ((self.simulate(th, forward_mode=True)[:, 1:] - self.nu[:, 1:]) / self.scale).reshape(-1)
        if self.eq is None:
            return r
        e = self.eq(th)
        return jnp.concatenate([r / np.sqrt(r.shape[0]), jnp.sqrt(self.eq_weight / e.shape[0]) * e])


@jax.jit
def _simulation_error(th, loss: ShootingLoss):
    return loss.simulation_error(th)


@jax.jit
def _loss_value(th, loss: ShootingLoss):
    return loss(th)


@functools.lru_cache(maxsize=8)
def _adam(learning_rate: float, steps: int) -> tuple[optax.GradientTransformation, Callable]:
    """The fit's optimiser and its compiled step ``(θ, state, loss) -> (θ, state, value)``;
    one per setting, so fits of the same settings share the compiled step."""
    schedule = optax.warmup_cosine_decay_schedule(0.0, learning_rate, min(50, steps // 10 + 1),
                                                  max(steps, 2), learning_rate * 0.05)
    opt = optax.apply_if_finite(optax.chain(optax.clip_by_global_norm(1.0), optax.adam(schedule)),
                                max_consecutive_errors=50)

    @jax.jit
    def step(th, state, loss: ShootingLoss):
        value, grad = jax.value_and_grad(loss)(th)
        updates, state = opt.update(grad, state, th)
        return optax.apply_updates(th, updates), state, value

    return opt, step


# ------------------------------------------------------------------ estimators


_LBFGS = optax.lbfgs()


@jax.jit
def _lbfgs_step(th, state, loss: ShootingLoss):
    """One L-BFGS step (its zoom line search included) on ``loss``: the windows are an
    argument, so every refinement of windows of one shape reuses this program."""
    value, grad = optax.value_and_grad_from_state(loss)(th, state=state)
    updates, state = _LBFGS.update(grad, state, th, value=value, grad=grad, value_fn=loss)
    return optax.apply_updates(th, updates), state, value


def _lbfgs(loss: ShootingLoss, th0, steps: int):
    th, state = th0, _LBFGS.init(th0)
    best, best_th = np.inf, th0
    for _ in range(steps):
        new_th, state, value = _lbfgs_step(th, state, loss)
        value = float(value)
        if not np.isfinite(value) or not all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(new_th)):
            break
        if value < best:
            best, best_th = value, th
        th = new_th
    final = float(_loss_value(th, loss))
    return (th, final) if np.isfinite(final) and final <= best else (best_th, best)


def _levenberg_marquardt(residuals, th0, args, steps: int):
    """Minimise ½‖r(θ)‖² with optimistix's Levenberg–Marquardt; θ0 back if it fails."""
    sol = optx.least_squares(residuals, optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10), th0,
                             args=args, max_steps=steps, throw=False)
    ok = all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(sol.value))
    return sol.value if ok else th0


def equation_error_residuals(log: Log, param: Parametrisation) -> EquationError:
    """θ -> the model's ν̇ minus the logged accelerations, over their std: (3 T,)."""
    Phi, acc = _feature_targets(log, param.asymmetric)
    return EquationError(jnp.asarray(Phi), jnp.asarray(acc), jnp.asarray(np.std(acc, axis=0)), param)


@jax.jit
def _mean_square(th, residuals: EquationError) -> jax.Array:
    return jnp.mean(residuals(th) ** 2)


def _call_residuals(th, loss: EquationError | ShootingLoss):
    """``loss.residuals(θ)``: a fixed function, so optimistix reuses its compiled solve for another
    :class:`EquationError` or :class:`ShootingLoss` of the same shapes (they are its ``args``)."""
    return loss.residuals(th)


def fit_equation_error(log: Log, param: Parametrisation, th0, steps: int = 100):
    """Least squares of the model's ν̇ on the logged accelerations (Levenberg–Marquardt).

    Gauss–Newton steps are insensitive to the very different scales of the parameters
    (thrust coefficients ~0.05 N, damping ~50 N s²/m²), where gradient methods crawl.
    Returns (θ, mean squared normalised residual).
    """
    residuals = equation_error_residuals(log, param)
    th = _levenberg_marquardt(_call_residuals, th0, residuals, steps)
    return th, float(_mean_square(th, residuals))


def fit_linear_regression(log: Log, asymmetric: bool = False) -> np.ndarray:
    """Unconstrained OLS of ν̇ on φ(ν, n) (asymmetric command features if asked): returns W (3, f)."""
    Phi, acc = _feature_targets(log, asymmetric)
    W, *_ = np.linalg.lstsq(np.asarray(Phi), acc, rcond=None)
    return W.T


@dataclass
class FitHistory:
    step: list[int] = field(default_factory=list)
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    refined: dict[str, Any] = field(default_factory=dict)
    resumed: dict[str, Any] = field(default_factory=dict)  # {"step", "seconds"} of a resumed fit


# the settings that do not change what the simulation-error fit computes (a checkpoint of a
# run with other values of these resumes; the fit's data is in the checkpoint's key itself)
_UNFITTED = ("progress", "name", "eval_data", "eval_runs")


def _fit_key(train: Windows, val: Windows, th0, scale, cfg: SysIdConfig, lam: float) -> str:
    """What a checkpoint of :func:`fit_simulation_error` must have been made from to resume
    it: the windows, the start θ, the scale and the fit's settings (a digest)."""
    h = hashlib.sha256()
    for a in (train.nu, train.cmd, val.nu, val.cmd, np.asarray(scale), *jax.tree.leaves(th0)):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    settings = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in _UNFITTED}
    h.update(json.dumps({**settings, "dt": [train.dt, val.dt], "eq_weight_used": lam}, sort_keys=True,
                        default=str).encode())
    return h.hexdigest()[:16]


def _resumed(checkpoint: Path | None, key: str):
    """The state a killed fit saved in ``checkpoint``, or None (none there, or another fit's)."""
    if checkpoint is None or not checkpoint.exists():
        return None
    try:
        saved = read_pickle(checkpoint)
    except Exception as exc:  # (a file no fit wrote: it is replaced by this fit's)
        logger.warning("%s is not a checkpoint of the simulation-error fit (%s): fitting from the start",
                       checkpoint, type(exc).__name__)
        return None
    if not isinstance(saved, dict) or saved.get("key") != key:
        logger.warning("%s holds the checkpoint of another fit (other logs, settings or start: the equation-error "
                       "start differs in its last bits on another kind of machine): fitting from the start", checkpoint)
        return None
    return saved


def fit_simulation_error(train: Windows, val: Windows, param: Parametrisation, th0, cfg: SysIdConfig,
                         scale, eq_residuals: EquationError | None = None, *,
                         checkpoint: str | Path | None = None) -> tuple[Any, FitHistory]:
    """Adam (then Levenberg–Marquardt or L-BFGS) on the multiple-shooting loss, early-stopped on ``val``.

    With ``cfg.eq_weight`` > 0 the training loss adds that weight times the mean squared
    ``eq_residuals`` (:func:`equation_error_residuals` of the training log): the fit must
    also explain the logged accelerations, which holds it near the equation-error
    solution. Early stopping always uses the simulation error on ``val`` alone.

    With ``checkpoint`` (a file path), the Adam loop saves its whole state there at every
    evaluation (atomically: θ, the optimiser's state, the best θ so far, the history), and
    a fit of the same windows, start and settings that finds it there resumes from it
    instead of from ``th0``: a fit killed and run again ends as the uninterrupted one,
    bit for bit. ``history.resumed`` then says from which step, and ``history.seconds``
    counts the killed run's time. The caller deletes the file once it no longer needs it.
    """
    if eq_residuals is not None and not isinstance(eq_residuals, EquationError):
        raise TypeError(f"eq_residuals must be equation_error_residuals(log, param), got {type(eq_residuals).__name__}")
    lam = float(cfg.eq_weight) if eq_residuals is not None else 0.0
    scale = jnp.asarray(scale)
    loss = ShootingLoss.of(train, param, scale, cfg.substeps, eq_residuals if lam else None, lam)
    val_data = ShootingLoss.of(val, param, scale, cfg.substeps)
    opt, step = _adam(float(cfg.learning_rate), int(cfg.steps))
    state = opt.init(th0)

    hist = FitHistory()
    th, best_th = th0, th0
    since_best, done, stopped, before = 0, 0, False, 0.0
    checkpoint = Path(checkpoint) if checkpoint is not None else None
    key = _fit_key(train, val, th0, scale, cfg, lam) if checkpoint is not None else ""
    saved = _resumed(checkpoint, key)
    if checkpoint is not None:
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
    if saved is not None and jax.tree.structure(saved["state"]) != jax.tree.structure(state):
        logger.warning("%s holds an optimiser state of another structure (another optax version?): fitting from "
                       "the start", checkpoint)
        saved = None
    if saved is not None:
        th, best_th, state = saved["th"], saved["best_th"], saved["state"]
        best, since_best, done, stopped = saved["best"], saved["since_best"], saved["step"], saved["stopped"]
        hist = FitHistory(**saved["history"])
        before = hist.seconds[-1] if hist.seconds else 0.0
        hist.resumed = {"step": done, "seconds": before}
        logger.info("resuming the simulation-error fit at step %d of %d from %s", done, cfg.steps, checkpoint)
    else:
        best = float(_simulation_error(th0, val_data))
    t0 = time.perf_counter() - before
    bar = tqdm(range(done, cfg.steps), desc="simulation-error fit", disable=not cfg.progress, leave=False,
               initial=done, total=cfg.steps)
    for i in bar:
        if stopped:
            break
        th, state, value = step(th, state, loss)
        if (i + 1) % cfg.eval_every == 0 or i + 1 == cfg.steps:
            v = float(_simulation_error(th, val_data))
            hist.step.append(i + 1), hist.train_loss.append(float(value))
            hist.val_loss.append(v), hist.seconds.append(time.perf_counter() - t0)
            bar.set_postfix(train=f"{float(value):.4f}", val=f"{v:.4f}")
            if np.isfinite(v) and v < best - 1e-6:
                best, best_th, since_best = v, th, 0
            else:
                since_best += 1
                stopped = since_best >= cfg.patience
            if checkpoint is not None:
                write_pickle_atomic(checkpoint, {
                    "key": key, "step": i + 1, "stopped": stopped, "best": best, "since_best": since_best,
                    "th": jax.device_get(th), "best_th": jax.device_get(best_th), "state": jax.device_get(state),
                    "history": dataclasses.asdict(hist)})
    bar.close()
    if cfg.refine != "none" and cfg.refine_steps > 0:
        if cfg.refine == "lm":
            th_r = _levenberg_marquardt(_call_residuals, best_th, loss, cfg.refine_steps)
        else:
            th_r, _ = _lbfgs(loss, best_th, cfg.refine_steps)
        v = float(_simulation_error(th_r, val_data))
        accepted = bool(np.isfinite(v) and v < best)
        if accepted:
            best, best_th = v, th_r
        hist.refined = {"method": cfg.refine, "val_loss": v, "accepted": accepted}
        hist.step.append((hist.step[-1] if hist.step else 0) + cfg.refine_steps)
        # the training loss of the kept θ from the compiled Adam step's value (no new compilation
        # of the solve; the step's update is discarded)
        train_value = step(best_th, state, loss)[2] if cfg.steps > 0 else _loss_value(best_th, loss)
        hist.train_loss.append(float(train_value)), hist.val_loss.append(best)
        hist.seconds.append(time.perf_counter() - t0)
    return best_th, hist


# ------------------------------------------------------------------ evaluation


def nrmse_accel(W_feat, log: Log) -> dict[str, float]:
    """One-step acceleration NRMSE per DOF: RMSE(ν̇_model - ν̇_logged) / std(ν̇_logged)."""
    phi, acc = _feature_targets(log, is_asymmetric(W_feat, len(log.command_columns)))
    pred = phi @ np.asarray(W_feat).T
    return {d: float(np.sqrt(np.mean((pred[:, i] - acc[:, i]) ** 2)) / np.std(acc[:, i]))
            for i, d in enumerate(DOF)}


def window_nrmse(sim: np.ndarray, nu: np.ndarray, std: np.ndarray) -> dict[str, float]:
    """NRMSE per DOF of simulated windows (N, K, 3) against the measured ``nu``, over every
    sample after the start, divided by ``std`` (the measured velocity's std over the split)."""
    err = sim[:, 1:] - nu[:, 1:]
    return {d: float(np.sqrt(np.mean(err[..., i] ** 2)) / std[i]) for i, d in enumerate(DOF)}


def free_simulation(W_feat, log: Log, window_s: float = 30.0, restart_s: float = 15.0,
                    substeps: int = 1) -> tuple[dict[str, float], Windows, np.ndarray]:
    """Free simulation over ``window_s`` windows restarted every ``restart_s`` from the measured state.

    Returns the NRMSE per DOF (RMSE over all window samples / std of the measured
    velocity over the split), the windows and the simulated velocities.
    """
    return free_simulations([W_feat], [log], window_s, restart_s, substeps)[0][0]


def free_simulations(Ws, logs, window_s: float = 30.0, restart_s: float = 15.0,
                     substeps: int = 1) -> list[list[tuple[dict[str, float], Windows, np.ndarray]]]:
    """:func:`free_simulation` of every model in ``Ws`` on every log in ``logs``: ``out[i][j]``.

    The windows of all the logs go through one solve per model, so the solve compiles
    once for all of them (a solve of another window count compiles again)."""
    if len({log.sample_period_s for log in logs}) > 1:  # windows of another length: solved apart
        cols = [free_simulations(Ws, [log], window_s, restart_s, substeps) for log in logs]
        return [[c[i][0] for c in cols] for i in range(len(Ws))]
    wins = [make_windows(log, window_s, restart_s) for log in logs]
    nu0 = jnp.asarray(np.concatenate([w.nu[:, 0] for w in wins]))
    cmd = jnp.asarray(np.concatenate([w.cmd for w in wins]))
    bounds = np.cumsum([0] + [w.nu.shape[0] for w in wins])
    stds = [log.concat("nu").std(axis=0) for log in logs]
    out = []
    for W_feat in Ws:
        sim_all = np.asarray(simulate_windows_jit(jnp.asarray(W_feat), nu0, cmd, dt=wins[0].dt, substeps=substeps))
        row = []
        for j, (win, std) in enumerate(zip(wins, stds)):
            sim = sim_all[bounds[j]:bounds[j + 1]]
            nrmse = window_nrmse(sim, win.nu, std)
            if not np.isfinite(sim).all():
                nrmse = {d: float("inf") for d in DOF}
            row.append((nrmse, win, sim))
        out.append(row)
    return out


def split_metrics(Ws, logs, substeps: int = 1):
    """``{"nrmse_sim_30s", "nrmse_accel"}`` of every model on every log, ``metrics[i][j]``, and
    the :func:`free_simulations` they come from (one solve per model)."""
    sims = free_simulations(Ws, logs, substeps=substeps)
    metrics = []
    for W_feat, row in zip(Ws, sims):
        metrics.append([])
        for log, (nrmse, _, _) in zip(logs, row):
            m: dict[str, Any] = {"nrmse_sim_30s": nrmse}
            if any(r.nu_dot is not None for r in log.runs):
                m["nrmse_accel"] = nrmse_accel(W_feat, log)
            metrics[-1].append(m)
    return metrics, sims


@dataclass
class Identification:
    """Result of :func:`identify`."""

    vehicle: Vehicle
    planar: PlanarVehicle
    W: np.ndarray
    report: dict[str, Any]
    history: FitHistory
    eval_log: Log
    eval_windows: Windows  # the 30-s free-simulation windows of the eval log
    eval_sim: np.ndarray  # (N, K, 3) the identified model's simulation of them


def _same_file(a: str, b: str) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def split_logs(log: Log, eval_log: Log | None, cfg: SysIdConfig) -> tuple[Log, Log, Log]:
    """(fit, validation, eval) logs from the config's run lists."""
    fit_ids = cfg.fit_runs if cfg.fit_runs is not None else [
        r for r in log.run_ids if r not in (cfg.eval_runs or [])]
    if cfg.val_runs is not None:
        val_ids = list(cfg.val_runs)
        outside = sorted(set(val_ids) - set(fit_ids))
        if outside:  # an eval run there would early-stop on the data the report calls unseen
            raise ConfigError(f"sysid.val_runs {outside} are not among the fit runs {fit_ids}: the early-stopping "
                              "runs are taken out of sysid.fit_runs")
    else:
        val_ids = [fit_ids[-1]] if len(fit_ids) > 1 else []
    train_ids = [r for r in fit_ids if r not in val_ids]
    if not train_ids:
        raise ConfigError(f"no runs left to fit on (fit_runs={fit_ids}, val_runs={val_ids})")
    train = log.select(train_ids)
    val = log.select(val_ids) if val_ids else train
    same_file = eval_log is not None and _same_file(eval_log.source, log.source)
    if eval_log is None or same_file:  # then the eval runs must be runs the fit never sees
        eval_ids = cfg.eval_runs if cfg.eval_runs is not None else ([] if eval_log is None else eval_log.run_ids)
        overlap = sorted(set(eval_ids) & set(fit_ids))
        if overlap:
            raise ConfigError(f"runs {overlap} are both fitted and evaluated"
                              + (" (sysid.eval_data is the fitted log)" if same_file else ""))
    if eval_log is None:
        if not eval_ids:  # reported as "eval", but the fit early-stopped on these runs
            logger.warning("no unseen run to evaluate on (sysid.eval_runs is empty, no sysid.eval_data): the "
                           "report's eval split is the early-stopping run(s) %s, which the fit saw", val.run_ids)
        eval_log = log.select(eval_ids) if eval_ids else val
    else:
        eval_log = eval_log.select(cfg.eval_runs) if cfg.eval_runs is not None else eval_log
    return train, val, eval_log


def fitted_thrusters(prior: Vehicle) -> tuple[int, ...]:
    """The thrusters of ``prior`` that a planar fit identifies: those that give surge, sway or
    yaw force (a vertical thruster gives none; it is kept as the prior has it). A ConfigError
    where there are none."""
    idx = tuple(int(j) for j in np.flatnonzero(~planar_inert(to_planar(prior))))
    if not idx:
        raise ConfigError(f"prior vehicle {prior.name!r}: none of its thrusters {list(command_names(prior))} gives "
                          "surge, sway or yaw force, so a planar fit has nothing to identify them from")
    return idx


def inclined_thrusters(prior: Vehicle, fitted: Sequence[int]) -> list[str]:
    """The names of the ``fitted`` thrusters that also push in heave (inclined ones): the
    identified vehicle keeps their fitted horizontal force only (a horizontal thruster keeps
    its mounting height, :func:`embed_planar`)."""
    A = np.asarray(prior.thrusters.allocation)
    return [command_names(prior)[j] for j in fitted if A[2, j] != 0]


def check_log_commands(log: Log, prior: Vehicle, fitted: Sequence[int] | None = None) -> tuple[int, ...]:
    """The prior's thrusters that the log's command columns are: every thruster's, or those a
    planar fit identifies (``fitted``, default :func:`fitted_thrusters`: a log need not hold a
    vertical thruster's). A ConfigError for another number of columns, and a warning where the
    columns are not named after those thrusters (they are taken in order; a log read with
    ``load_log(..., command_columns=...)`` of those names is)."""
    n, names = prior.thrusters.num_thrusters, command_names(prior)
    fitted = fitted_thrusters(prior) if fitted is None else tuple(fitted)
    cols = len(log.command_columns)
    if cols not in (n, len(fitted)):
        which = "" if len(fitted) == n else f" ({len(fitted)} of them push in the plane: {[names[j] for j in fitted]})"
        raise ConfigError(f"prior vehicle has {n} thrusters{which}, the log {cols} command columns")
    index = tuple(range(n)) if cols == n else fitted
    if tuple(log.command_columns) != tuple(names[j] for j in index):
        logger.warning("the log's command columns %s are not the prior's thruster names %s: taken in that order",
                       list(log.command_columns), [names[j] for j in index])
    return index


def fitted_commands(log: Log, prior: Vehicle, fitted: Sequence[int] | None = None) -> Log:
    """The log with the command columns of the thrusters a planar fit identifies only
    (``fitted``, default :func:`fitted_thrusters`; :func:`check_log_commands`)."""
    fitted = fitted_thrusters(prior) if fitted is None else tuple(fitted)
    index = check_log_commands(log, prior, fitted)
    if index == fitted:
        return log
    keep = [index.index(j) for j in fitted]
    runs = tuple(dataclasses.replace(r, cmd=r.cmd[:, keep]) for r in log.runs)
    return Log(runs, log.source, log.sample_period_s, tuple(log.command_columns[k] for k in keep))


def identify(log: Log, prior: Vehicle, cfg: SysIdConfig, eval_log: Log | None = None, *,
             checkpoint: str | Path | None = None) -> Identification:
    """Equation-error initialisation, then the simulation-error fit; metrics of all estimators.

    ``checkpoint``: the file the simulation-error fit keeps its progress in, and resumes from
    (:func:`fit_simulation_error`); ``report["timing"]`` then counts the killed run's fit time
    up to its last save and says from which step it resumed."""
    cfg.validate()
    t_start = time.perf_counter()
    fitted = fitted_thrusters(prior)  # (a vertical thruster is kept as the prior has it)
    if inclined := inclined_thrusters(prior, fitted):
        logger.warning("thrusters %s of the prior also push in heave: the identified vehicle keeps only their fitted "
                       "horizontal force and yaw moment (the fit is planar)", inclined)
    log, eval_log = (None if x is None else fitted_commands(x, prior, fitted) for x in (log, eval_log))
    limit = np.asarray(prior.thrusters.command_limit)[list(fitted)]
    for line in [w for x in (log, eval_log) if x is not None for w in unit_warnings(x, limit)]:
        logger.warning("%s", line)
    train, val, ev = split_logs(log, eval_log, cfg)
    if cfg.command_lead == "auto":  # (on central differences of ν where a run logs no accelerations)
        lead, lead_scores = choose_command_lead(train, val, cfg.max_command_lead)
    else:
        lead, lead_scores = int(cfg.command_lead), {}
    fit_log = shift_commands(log.select(sorted(set(train.run_ids) | set(val.run_ids))), lead)
    train, val, ev = (shift_commands(x, lead) for x in (train, val, ev))
    prior_planar = select_thrusters(to_planar(prior), fitted)
    param = make_parametrisation(cfg, prior_planar)
    th0 = param.init(prior_planar)

    t0 = time.perf_counter()
    th_eq, _ = fit_equation_error(train, param, th0, cfg.eq_steps)
    t_eq = time.perf_counter() - t0
    W_lr = fit_linear_regression(train)

    scale = np.maximum(train.concat("nu").std(axis=0), 1e-6)
    win_train = make_windows(train, cfg.window_s, cfg.window_stride_s)
    win_val = make_windows(val, cfg.window_s, cfg.window_stride_s)
    t0 = time.perf_counter()
    th_sim, hist = fit_simulation_error(win_train, win_val, param, th_eq, cfg, scale,
                                        equation_error_residuals(train, param) if cfg.eq_weight else None,
                                        checkpoint=checkpoint)
    earlier = hist.resumed.get("seconds", 0.0)  # the killed run's fit, up to its last save
    t_sim = time.perf_counter() - t0 + earlier

    planar = vehicle_of(th_sim, param)
    W = np.asarray(feature_weights_jit(planar))
    W_eq = np.asarray(feature_weights_jit(vehicle_of(th_eq, param)))
    metrics, sims = split_metrics([W, W_eq, W_lr], [fit_log, ev], cfg.substeps)
    (m_train, m_eval), (eq_train, eq_eval), (lr_train, lr_eval) = metrics
    report = {
        "train": m_train,
        "eval": m_eval,
        "equation_error": {"train": eq_train, "eval": eq_eval},
        "linear_regression": {"train": lr_train, "eval": lr_eval},
        "runs": {"train": train.run_ids, "val": val.run_ids, "eval": ev.run_ids, "eval_source": ev.source},
        "command_lead": {"samples": lead, "seconds": lead * log.sample_period_s,
                         "val_nrmse_accel_by_lead": lead_scores},
        "timing": {"equation_error_s": t_eq, "simulation_error_s": t_sim,
                   "total_s": time.perf_counter() - t_start + earlier,
                   "steps": hist.step[-1] if hist.step else 0, "refinement": hist.refined,
                   "windows": int(win_train.nu.shape[0]), **({"resumed": hist.resumed} if hist.resumed else {})},
    }
    vehicle = embed_planar(planar, prior, cfg.name, fitted)
    _, eval_windows, eval_sim = sims[0][1]
    return Identification(vehicle=vehicle, planar=planar, W=W, report=report, history=hist, eval_log=ev,
                          eval_windows=eval_windows, eval_sim=eval_sim)
