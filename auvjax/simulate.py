"""Integration of the planar model, vmapped over contexts.

State y = (u, v, r, x, y, ψ). Thruster commands come from an open-loop
:class:`~auvjax.inputs.SineExcitation`. Two kinds of integration:

* **Fixed step** (default): an explicit Runge–Kutta method in a ``lax.scan`` with
  ``substeps`` steps per output sample. ``solver`` picks the Butcher tableau: classic
  ``"rk4"`` or diffrax's own ``"tsit5"``, ``"dopri5"``, ``"dopri8"``, ``"bosh3"``,
  ``"heun"``. The default, Tsit5 with 3 steps per second (h = 1/3 s, 18 right-hand
  sides per sample), is the cheapest choice that keeps the relative RMS velocity error
  below 1e-4 over the 100-context table; RK4 needs h = 0.2 s (20 evaluations) for the
  same. ``tests/test_simulate.py`` checks RK4's order and the errors against a tight
  diffrax Dopri8 reference. At small steps every fixed-step method drops towards
  order 3, because |ν|ν and n|n| have discontinuous second derivatives at zero
  crossings; the adaptive solvers handle those by step rejection.
* **Adaptive** (``adaptive=True``): ``diffrax.diffeqsolve`` with a PID controller that
  is told where the excitation periods switch.

The fixed-step hot path (:func:`_fixed_step_batch`) evaluates ν̇ in regressor form
W φ(ν, n) (:func:`~auvjax.dynamics.planar_feature_weights`) with the contexts along
the minor axis, so each RK stage is one vectorised loop kernel; it advances the
sinusoidal commands by exact rotations and integrates (cos ψ, sin ψ) within a sample,
so no stage evaluates a sine; the stages carry only (u, v, r, cos ψ, sin ψ), since the
pose enters no right-hand side; and it emits ν̇ (its first stage), τ and the commands
at every sample. Time is never accumulated: sample k is at k·Δt in float64, so nothing
drifts over 40,000 s. The run is split into chunks along time (one compiled program
reused) to show progress and stop at the first diverging chunk; one chunk is in flight
while the previous one is checked and copied out.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from functools import partial

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jaxtyping import Array, Float
from tqdm.auto import tqdm

from auvjax.dynamics import (
    command_features,
    is_asymmetric,
    planar_accel,
    planar_feature_weights,
    planar_kinematics,
    thrust_feature_weights,
    velocity_feature_rows,
)
from auvjax.errors import ConfigError, SimulationDivergedError
from auvjax.inputs import SineExcitation, command
from auvjax.thrusters import thruster_tau
from auvjax.vehicle import PlanarVehicle

DIFFRAX_SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
}
SOLVERS = ("rk4", *DIFFRAX_SOLVERS)
DEFAULT_SOLVER = "tsit5"
DEFAULT_SUBSTEPS = 3

# beyond these a simulated vehicle is physically implausible: it has diverged
MAX_SPEED = 50.0  # m/s and rad/s


@struct.dataclass
class Simulation:
    """Simulated trajectories of C contexts at T samples.

    Attributes:
        t: (T,) sample times, s.
        nu: (C, T, 3) body velocity (u, v, r), m/s and rad/s.
        eta: (C, T, 3) pose (x, y, ψ), m and rad.
        nu_dot: (C, T, 3) body acceleration from the model, m/s² and rad/s².
        cmd: (C, T, n) thruster commands.
        tau: (C, T, 3) generalised force (X, Y, N), N and N·m.
    """

    t: Float[Array, " T"]
    nu: Float[Array, "C T 3"]
    eta: Float[Array, "C T 3"]
    nu_dot: Float[Array, "C T 3"]
    cmd: Float[Array, "C T n"]
    tau: Float[Array, "C T 3"]


def planar_rhs(Minv, params: PlanarVehicle, exc: SineExcitation, t, y):
    """dy/dt for y = (ν, η) of one context at time t (s)."""
    nu, eta = y[:3], y[3:]
    nu_dot = planar_accel(Minv, params, nu, command(exc, t))
    return jnp.concatenate([nu_dot, planar_kinematics(eta, nu)])


def tableau(method: str) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...], tuple[float, ...]]:
    """Butcher tableau (a, b, c) of a fixed-step explicit method, as Python floats.

    ``"rk4"`` is the classic method; the others are diffrax's own tableaus. Trailing
    stages with zero weight (the FSAL/error-estimate stages) are dropped: fixed steps
    need no error estimate.
    """
    if method == "rk4":
        return ((0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1 / 6, 1 / 3, 1 / 3, 1 / 6), (0.0, 0.5, 0.5, 1.0)
    if method not in DIFFRAX_SOLVERS:
        raise ConfigError(f"unknown solver {method!r}; valid solvers: {list(SOLVERS)}")
    tab = DIFFRAX_SOLVERS[method].tableau
    b = [float(x) for x in np.asarray(tab.b_sol)]
    a = [tuple(float(x) for x in np.asarray(row)) for row in tab.a_lower]
    c = [0.0] + [float(x) for x in np.asarray(tab.c)]
    while b and b[-1] == 0.0:
        b.pop()
    s = len(b)
    return tuple(a[: s - 1]), tuple(b), tuple(c[:s])


def _stage_rhs(W_nu, z, accel_cmd):
    """One RK stage of the fixed-step hot path: z = (u, v, r, cos ψ, sin ψ) -> (ż, ẋ, ẏ, ψ̇).

    ν̇ = W_ν φ_ν(ν) + a_n, where a_n = W_n φ_n(n) is the commands' part, computed for
    all stage times of a sample at once. The heading is carried as (cos ψ, sin ψ), with
    d/dt (cos ψ, sin ψ) = r (-sin ψ, cos ψ), so a stage evaluates no transcendental
    function (its two sines and two cosines were most of its arithmetic). The pose
    (x, y, ψ) enters no stage, so it is not part of z: its rates are only summed at the
    end of the step.

    Shapes: W_nu (3, 18, ...), z (5, ...), accel_cmd (3, ...), with trailing batch axes;
    returns (8, ...) rows (u̇, v̇, ṙ, d cos ψ/dt, d sin ψ/dt, ẋ, ẏ, ψ̇).
    """
    u, v, r, cp, sp = z[0], z[1], z[2], z[3], z[4]
    # W φ unrolled into element-wise FMAs on contiguous rows: one vectorised loop kernel
    nu_dot = accel_cmd + sum(W_nu[:, f] * phi_f for f, phi_f in enumerate(velocity_feature_rows(z)))
    return jnp.stack([nu_dot[0], nu_dot[1], nu_dot[2], -r * sp, r * cp, cp * u - sp * v, sp * u + cp * v, r])


def _fixed_step_batch(W, W_tau, amplitude, omega, phase0, y0, *, samples_per_segment: int,
                      dt: float, substeps: int, method: str, unroll: int):
    """Fixed-step explicit RK over whole period segments, contexts along the last axis.

    Contexts are the minor (last) axis, so each RK stage is one element-wise kernel
    over contiguous rows of C values, which XLA:CPU vectorises. (A vmap over a leading
    context axis gave (C, 6) blocks with a six-way branch per element: 2.5× slower.)

    The commands a sin(φ0 + ω t) have constant ω within a segment, so (sin φ, cos φ) is
    carried from sample to sample and advanced by exact precomputed rotations: no
    transcendental function is evaluated for the commands at the RK stages. The heading
    (cos ψ, sin ψ) is integrated with the state within a sample and reset to the exact
    values at every sample, so its error does not accumulate. The stages carry only
    z = (u, v, r, cos ψ, sin ψ): the pose (x, y, ψ) enters no right-hand side, so its
    rates are summed once per step instead of being formed at every stage (10% faster).

    Args:
        W: (3, f, C) regressor weights (:func:`~auvjax.dynamics.planar_feature_weights`).
        W_tau: (3, c, C) thrust weights (:func:`~auvjax.dynamics.thrust_feature_weights`);
            c = 2n, or 4n for asymmetric thrusters.
        amplitude: (n, C); omega, phase0: (S, n, C) angular frequency (rad/s) and start phase.
        y0: (6, C) state (u, v, r, x, y, ψ) at the first segment's start.
    Returns:
        (S·L, 12 + n, C) rows (u, v, r, x, y, ψ, u̇, v̇, ṙ, X, Y, N, n_1..n_n) at every
        sample (ν̇, τ and n at the sample time), and the (6, C) state after the last one.
    """
    a, b, c = tableau(method)
    h = dt / substeps
    n_cmd, n_phi = amplitude.shape[0], W_tau.shape[1]
    asymmetric = is_asymmetric(W, n_cmd)
    W_cmd, W_nu = W[:, :n_phi], W[:, n_phi:]
    if asymmetric:  # forward / reverse columns of [n|n|, n]: for n ≥ 0, n² = n|n| and |n| = n
        q, l, e2, e1 = (W_cmd[:, k * n_cmd:(k + 1) * n_cmd] for k in range(4))
        W_fwd, W_rev = jnp.concatenate([q + e2, l + e1], 1), jnp.concatenate([q - e2, l - e1], 1)
    stage_offsets = [j * h + ci * h for j in range(substeps) for ci in c]
    # stage times within a sample, then its end
    offsets = jnp.asarray(stage_offsets + [dt], dtype=W.dtype)[:, None, None]

    def segment(y, seg):
        w, ph = seg
        rc, rs = jnp.cos(w * offsets), jnp.sin(w * offsets)  # (K, n, C)

        def sample(carry, _):
            y, s, co = carry
            cmds = amplitude * (s * rc + co * rs)  # (K, n, C) commands at every stage time
            phi_cmd = command_features(cmds.swapaxes(0, 1), asymmetric)  # (c, K, C)
            if asymmetric:
                fwd = cmds.swapaxes(0, 1) >= 0  # (n, K, C)
                accel_cmd = sum(jnp.where(fwd[f % n_cmd][:, None], W_fwd[None, :, f], W_rev[None, :, f])
                                * phi_cmd[f, :, None] for f in range(2 * n_cmd))
            else:
                accel_cmd = sum(W_cmd[None, :, f] * phi_cmd[f, :, None] for f in range(n_phi))  # (K, 3, C)
            # the barrier on each stage below keeps XLA from fusing a whole step into every
            # consumer; this one does not survive fusion: XLA recomputes the commands' part
            # inside each stage, which measured faster than carrying it as loop state
            zn, accel_cmd = jax.lax.optimization_barrier(
                (jnp.concatenate([y[:3], jnp.cos(y[5:6]), jnp.sin(y[5:6])]), accel_cmd))
            pose = y[3:]
            for j in range(substeps):
                ks = []
                for i in range(len(b)):
                    zi = zn if i == 0 else zn + h * sum(aij * kj[:5] for aij, kj in zip(a[i - 1], ks) if aij)
                    ks.append(jax.lax.optimization_barrier(_stage_rhs(W_nu, zi, accel_cmd[j * len(c) + i])))
                if j == 0:  # the first stage is ν̇ at the sample
                    tau = sum(W_tau[:, f] * phi_cmd[f, 0] for f in range(n_phi))
                    row = jnp.concatenate([y, ks[0][:3], tau, cmds[0]])
                step = h * sum(bi * ki for bi, ki in zip(b, ks) if bi)
                zn, pose = zn + step[:5], pose + step[5:]
            s_next = s * rc[-1] + co * rs[-1]
            c_next = co * rc[-1] - s * rs[-1]
            return (jnp.concatenate([zn[:3], pose]), s_next, c_next), row

        (y, _, _), rows = jax.lax.scan(sample, (y, jnp.sin(ph), jnp.cos(ph)), None,
                                       length=samples_per_segment, unroll=unroll)
        return y, rows

    y_end, rows = jax.lax.scan(segment, y0, (omega, phase0))
    return rows.reshape(-1, *rows.shape[2:]), y_end


def _diverged(states):
    """(C, T) mask of the samples whose state is non-finite or implausibly fast."""
    return ~jnp.isfinite(states).all(-1) | (jnp.abs(states[..., :3]) > MAX_SPEED).any(-1)


@partial(jax.jit, static_argnames=("samples_per_segment", "dt", "substeps", "method", "unroll", "transpose"))
def _fixed_step_chunk(W, W_tau, amplitude, omega, phase0, y0, *, transpose: bool, **kw):
    """:func:`_fixed_step_batch`, then its rows and their divergence mask (C, T).

    The rows are (C, T, 12 + n) with ``transpose``, else the loop's own (T, 12 + n, C).
    """
    rows, y_end = _fixed_step_batch(W, W_tau, amplitude, omega, phase0, y0, **kw)
    bad = _diverged(jnp.transpose(rows[:, :6], (2, 0, 1)))
    return (jnp.transpose(rows, (2, 0, 1)) if transpose else rows), y_end, bad


_feature_weights = jax.jit(jax.vmap(planar_feature_weights))
_thrust_weights = jax.jit(jax.vmap(thrust_feature_weights))


def _diffrax_context(params, exc, y0, k0, num_samples: int, dt: float, solver: str,
                     rtol: float, atol: float, max_steps: int):
    Minv = jnp.linalg.inv(params.M)
    term = diffrax.ODETerm(lambda t, y, args: planar_rhs(Minv, params, exc, t, y))
    t0 = k0 * dt
    ts = t0 + jnp.arange(num_samples + 1) * dt
    S = exc.period.shape[0]
    controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if S > 1:  # tell the controller where the periods switch (slope kinks)
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jnp.arange(1, S) * exc.segment_s)
    sol = diffrax.diffeqsolve(
        term, DIFFRAX_SOLVERS[solver](), t0=ts[0], t1=ts[-1], dt0=min(dt, 0.1), y0=y0,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller, max_steps=max_steps,
    )
    return sol.ys[:-1], sol.ys[-1]


@partial(jax.jit, static_argnames=("num_samples", "dt", "solver", "rtol", "atol", "max_steps"))
def _diffrax_chunk(params, exc, y0, k0, *, num_samples, dt, solver, rtol, atol, max_steps):
    one = partial(_diffrax_context, num_samples=num_samples, dt=dt, solver=solver,
                  rtol=rtol, atol=atol, max_steps=max_steps)
    # per-field axes: parameters, excitation and initial state per context; start index shared
    return jax.vmap(one, in_axes=(0, 0, 0, None))(params, exc, y0, k0)


@jax.jit
def outputs(params: PlanarVehicle, exc: SineExcitation, t: Float[Array, " T"],
            states: Float[Array, "C T 6"]):
    """Commands, τ and ν̇ at the sample times, vectorised over contexts and samples."""

    def per_context(p, e, ys):
        Minv = jnp.linalg.inv(p.M)
        cmd = jax.vmap(command, in_axes=(None, 0))(e, t)
        tau = thruster_tau(p.thrusters, cmd)
        nu_dot = jax.vmap(lambda nu, c: planar_accel(Minv, p, nu, c))(ys[:, :3], cmd)
        return cmd, tau, nu_dot

    return jax.vmap(per_context)(params, exc, states)


def _check_chunk(bad: np.ndarray, t: np.ndarray, descriptions: Sequence[str] | None):
    """Raise for the first diverged sample of a (C, T) mask (see :func:`_diverged`)."""
    if bad.any():
        c, k = np.argwhere(bad)[0]
        what = f" ({descriptions[c]})" if descriptions is not None else ""
        raise SimulationDivergedError(
            f"simulation diverged in context {c}{what} at t = {t[k]:.2f} s: the state is "
            f"non-finite or exceeds {MAX_SPEED} m/s (rad/s). Check the vehicle parameters "
            f"(damping, mass matrix) and the command amplitude.",
            context=int(c), time_s=float(t[k]),
            description=descriptions[c] if descriptions is not None else "",
        )


def context_sharding(num_contexts: int, ndim: int = 1, axis: int = 0):
    """A NamedSharding of the context axis ``axis`` of ``ndim``-d arrays over the local devices.

    None for one device. (Local: in a job of several processes, :mod:`auvjax.distributed`,
    one process simulates the dataset on its own devices while the others wait.)
    With several devices (GPUs, or CPU cores exposed by
    ``XLA_FLAGS=--xla_force_host_platform_device_count=N``) the integration is
    partitioned along contexts; each device integrates its share. Used when the number
    of contexts divides evenly; the result equals the single-device one up to float
    reduction order.
    """
    devices = jax.local_devices()
    if len(devices) < 2 or num_contexts % len(devices):
        return None
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    spec = [None] * ndim
    spec[axis] = "contexts"
    return NamedSharding(Mesh(np.asarray(devices), ("contexts",)), PartitionSpec(*spec))


def _lanes(x, sharded: bool):
    """A copy of ``x`` with its leading (context) axis moved last, contiguous, on the devices."""
    x = np.ascontiguousarray(np.moveaxis(np.asarray(x), 0, -1))
    sharding = context_sharding(x.shape[-1], x.ndim, x.ndim - 1) if sharded else None
    return jax.device_put(x, sharding) if sharding is not None else jnp.asarray(x)


def simulate(
    params: PlanarVehicle,
    excitation: SineExcitation,
    duration_s: float = 40_000.0,
    sample_rate_hz: float = 1.0,
    *,
    solver: str = DEFAULT_SOLVER,
    substeps: int = DEFAULT_SUBSTEPS,
    adaptive: bool = False,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    y0: Float[Array, "C 6"] | None = None,
    chunk_samples: int = 2_000,
    unroll: int = 1,
    descriptions: Sequence[str] | None = None,
    progress: bool = False,
    fixed_chunk: bool = False,
) -> Simulation:
    """Simulate every context of a batched parameter pytree, one vmapped call per chunk.

    Args:
        params: planar parameters with a leading context axis (C, ...).
        excitation: excitation with the same leading axis.
        duration_s: simulated time per context, s; T = round(duration_s · rate) samples.
        sample_rate_hz: output sample rate, Hz.
        solver: ``"rk4"`` or a diffrax solver name (see ``SOLVERS``).
        substeps: fixed steps per output sample (ignored when ``adaptive``).
        adaptive: integrate with diffrax's PID step-size control instead of fixed steps.
        rtol, atol: tolerances of the adaptive solve.
        y0: (C, 6) initial (u, v, r, x, y, ψ); at rest at the origin by default.
        chunk_samples: samples per compiled call (progress and early divergence stop;
            small enough that the allocator reuses each chunk's buffers).
        unroll: ``lax.scan`` unroll factor of the fixed-step loop.
        descriptions: context descriptions, used in divergence errors.
        progress: show a progress bar.
        fixed_chunk: integrate ``chunk_samples`` per call even when the simulation is
            shorter (the rest is dropped), so that simulations of any length share one
            compiled program (short, many: the switch missions).
    Raises:
        SimulationDivergedError: naming the first diverging context and time.
        ConfigError: for invalid arguments.
    """
    if solver not in SOLVERS:
        raise ConfigError(f"unknown solver {solver!r}; valid solvers: {list(SOLVERS)}")
    if adaptive and solver == "rk4":
        raise ConfigError("rk4 has no error estimate: choose an adaptive solver such as 'tsit5'")
    if not sample_rate_hz > 0:
        raise ConfigError(f"sample_rate_hz must be positive, got {sample_rate_hz}")
    if not duration_s > 0:
        raise ConfigError(f"duration_s must be positive, got {duration_s}")
    if int(substeps) < 1:
        raise ConfigError(f"substeps must be >= 1, got {substeps}")
    dt = 1.0 / float(sample_rate_hz)
    T = int(round(duration_s * sample_rate_hz))
    C = params.M.shape[0]
    shape, n = np.shape(excitation.period), params.thrusters.num_thrusters
    if len(shape) != 3 or shape[0] != C or shape[2] != n:
        got = f"{shape[0]} context(s) of {shape[2]} thruster(s)" if len(shape) == 3 else f"periods of shape {shape}"
        raise ConfigError(f"the excitation holds {got}, the parameters {C} context(s) of {n}: one excitation "
                          "per context, stacked (auvjax.inputs.draw_excitations)")
    y = jnp.zeros((C, 6)) if y0 is None else jnp.asarray(y0, dtype=jnp.float64)
    t = np.arange(T) * dt
    if not adaptive:
        L = excitation.segment_s * sample_rate_hz
        if abs(L - round(L)) > 1e-9 or round(L) < 1:
            raise ConfigError(
                f"fixed-step simulation needs a whole number of samples per period segment; "
                f"{excitation.segment_s} s at {sample_rate_hz} Hz gives {L:g}"
            )
        L = int(round(L))
        chunk = max(1, (int(chunk_samples) if fixed_chunk else min(int(chunk_samples), T)) // L) * L
        # the hot loop takes contexts along the last axis; with several devices the
        # contexts are spread over them (cores, GPUs)
        sharded = context_sharding(C) is not None
        W = _lanes(_feature_weights(params), sharded)  # (3, f, C)
        W_tau = _lanes(_thrust_weights(params.thrusters), sharded)  # (3, c, C)
        amplitude = _lanes(excitation.amplitude, sharded)  # (n, C)
        omega_all = 2.0 * np.pi / np.asarray(excitation.period)  # (C, S, n)
        phase_all = np.asarray(excitation.phase0)
        y = _lanes(y, sharded)  # (6, C)
    else:
        chunk = max(1, int(chunk_samples) if fixed_chunk else min(int(chunk_samples), T))
    rows = None  # (C, T, columns), filled chunk by chunk
    bar = tqdm(total=T, unit="sample", desc=f"simulating {C} contexts", disable=not progress,
               leave=False)
    def dispatch(k0, y):
        # every chunk has the same length (the last is padded, its extra samples dropped),
        # so the compiled program is reused
        if not adaptive:
            segs = np.minimum(np.arange(k0 // L, (k0 + chunk) // L), omega_all.shape[1] - 1)
            return _fixed_step_chunk(
                W, W_tau, amplitude, _lanes(omega_all[:, segs], sharded), _lanes(phase_all[:, segs], sharded), y,
                samples_per_segment=L, dt=dt, substeps=int(substeps), method=solver, unroll=int(unroll),
                transpose=not host_transpose,
            )
        ys, y = _diffrax_chunk(
            params, excitation, y, jnp.asarray(k0), num_samples=chunk, dt=dt,
            solver=solver, rtol=float(rtol), atol=float(atol),
            max_steps=int(64 * chunk * max(1.0, dt)) + 4096,
        )
        return ys, y, _diverged(ys)

    def collect(k0, ys, bad):
        nonlocal rows
        n = min(chunk, T - k0)
        _check_chunk(np.asarray(bad[:, :n]), t[k0:k0 + n], descriptions)
        part = np.asarray(ys)[:n].transpose(2, 0, 1) if host_transpose else np.asarray(ys)[:, :n]  # (C, n, F)
        if rows is None:
            rows = np.empty((C, T, part.shape[-1]), dtype=part.dtype)
        rows[:, k0:k0 + n] = part  # a copy: the chunk's buffers are freed, reused
        bar.update(n)

    # One chunk in flight: JAX dispatches asynchronously, so the next chunk integrates
    # while this thread checks and copies the previous one. When a CPU core is left
    # over (one device on a multi-core CPU) that copy also does the (T, F, C) -> (C, T, F)
    # transpose, off the integrating core; otherwise the device transposes.
    host_transpose = (not adaptive and jax.default_backend() == "cpu"
                      and (os.cpu_count() or 1) > jax.local_device_count())
    pending = None
    for k0 in range(0, T, chunk):
        ys, y, bad = dispatch(k0, y)
        if pending is not None:
            collect(*pending)
        pending = (k0, ys, bad)
    collect(*pending)
    bar.close()
    states = rows[..., :6]
    if adaptive:
        cmd, tau, nu_dot = outputs(params, excitation, jnp.asarray(t), jnp.asarray(states))
    else:  # the loop emitted ν̇, τ and the commands at every sample
        nu_dot, tau, cmd = rows[..., 6:9], rows[..., 9:12], rows[..., 12:]
    return Simulation(t=t, nu=states[..., :3], eta=states[..., 3:], nu_dot=np.asarray(nu_dot),
                      cmd=np.asarray(cmd), tau=np.asarray(tau))
