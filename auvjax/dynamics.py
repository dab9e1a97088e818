"""Pure Fossen 6-DOF and planar dynamics with McFarland–Whitcomb coupled damping.

    η̇ = J(η) ν
    M ν̇ + C(ν) ν + d(ν) + g(η) = τ,      d(ν) = (Σ_i |ν_i| D_i) ν + D_lin ν

Every function is a pure function of arrays and parameter pytrees, so it works
under ``jit``, ``vmap`` and ``grad``. The same functions serve the 6-DOF model
(ν of length 6) and the planar surge–sway–yaw model (ν = (u, v, r)); the planar
parameters come from :func:`auvjax.vehicle.to_planar`.

Small matrix–vector products are written as broadcast-multiply-reduce
(:func:`matvec`): under ``vmap`` over hundreds of contexts XLA fuses them with the
surrounding element-wise work, where a batched GEMM call on 3×3 operands would be
a separate, slow kernel on CPU.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from auvjax.thrusters import thruster_tau
from auvjax.vehicle import PlanarVehicle, Thrusters, Vehicle, skew


def matvec(A: Float[Array, "... n m"], x: Float[Array, "... m"]) -> Float[Array, "... n"]:
    """A @ x for small A, as a fusible multiply-reduce."""
    return jnp.sum(A * x[..., None, :], axis=-1)


def kinematics_matrix(eta: Float[Array, " 6"]) -> Float[Array, "6 6"]:
    """J(η) for zyx Euler angles: η̇ = J(η) ν (Fossen 2011, Eq. 2.40).

    Args:
        eta: (6,) position (m) in NED and Euler angles φ, θ, ψ (rad).
    Returns:
        (6, 6) block-diagonal [R(Θ), 0; 0, T(Θ)].
    """
    phi, theta, psi = eta[3], eta[4], eta[5]
    cf, sf = jnp.cos(phi), jnp.sin(phi)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    cp, sp = jnp.cos(psi), jnp.sin(psi)
    R = jnp.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
            [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
            [-st, ct * sf, ct * cf],
        ]
    )
    T = jnp.array(
        [
            [1.0, sf * st / ct, cf * st / ct],
            [0.0, cf, -sf],
            [0.0, sf / ct, cf / ct],
        ]
    )
    Z = jnp.zeros((3, 3))
    return jnp.block([[R, Z], [Z, T]])


def planar_kinematics(eta: Float[Array, " 3"], nu: Float[Array, " 3"]) -> Float[Array, " 3"]:
    """η̇ = R(ψ) ν for η = (x, y, ψ) and ν = (u, v, r)."""
    c, s = jnp.cos(eta[2]), jnp.sin(eta[2])
    u, v, r = nu[0], nu[1], nu[2]
    return jnp.stack([c * u - s * v, s * u + c * v, r])


def coriolis_matrix(M: Float[Array, "n n"], nu: Float[Array, " n"]) -> Float[Array, "n n"]:
    """Coriolis–centripetal matrix C(ν) of a symmetric M in Fossen's skew-symmetric form.

    For n = 6 (Fossen 2011, Thm. 3.2), with a = M11 ν1 + M12 ν2 and b = M21 ν1 + M22 ν2:
    C = [[0, -S(a)], [-S(a), -S(b)]]. For n = 3 it is the planar restriction with
    ν = (u, v, r): C = [[0, 0, -a_y], [0, 0, a_x], [a_y, -a_x, 0]] with
    (a_x, a_y) = the surge and sway rows of M ν.
    """
    n = nu.shape[-1]
    if n == 6:
        a = matvec(M[:3, :3], nu[:3]) + matvec(M[:3, 3:], nu[3:])
        b = matvec(M[3:, :3], nu[:3]) + matvec(M[3:, 3:], nu[3:])
        Sa, Sb = skew(a), skew(b)
        return jnp.block([[jnp.zeros((3, 3)), -Sa], [-Sa, -Sb]])
    if n == 3:
        Mnu = matvec(M, nu)
        ax, ay = Mnu[0], Mnu[1]
        z = jnp.zeros_like(ax)
        return jnp.stack(
            [jnp.stack([z, z, -ay]), jnp.stack([z, z, ax]), jnp.stack([ay, -ax, z])]
        )
    raise ValueError(f"coriolis_matrix: ν must have 3 or 6 entries, got {n}")


def coriolis_force(M: Float[Array, "n n"], nu: Float[Array, " n"]) -> Float[Array, " n"]:
    """C(ν) ν without forming C (same result, fewer operations)."""
    if nu.shape[-1] == 3:
        Mnu = matvec(M, nu)
        ax, ay = Mnu[0], Mnu[1]
        u, v, r = nu[0], nu[1], nu[2]
        return jnp.stack([-ay * r, ax * r, ay * u - ax * v])
    return matvec(coriolis_matrix(M, nu), nu)


def damping_matrix(
    D: Float[Array, "n n n"], nu: Float[Array, " n"], D_lin: Float[Array, "n n"] | None = None
) -> Float[Array, "n n"]:
    """McFarland–Whitcomb damping matrix Σ_i |ν_i| D_i (+ D_lin)."""
    Dn = jnp.sum(jnp.abs(nu)[:, None, None] * D, axis=0)
    return Dn if D_lin is None else Dn + D_lin


def damping_force(
    D: Float[Array, "n n n"], nu: Float[Array, " n"], D_lin: Float[Array, "n n"] | None = None
) -> Float[Array, " n"]:
    """d(ν) = (Σ_i |ν_i| D_i) ν (+ D_lin ν), in N and N·m.

    Args:
        D: (n, n, n) stack of D_i; D[i] is weighted by |ν_i|.
        nu: (n,) body velocity.
        D_lin: optional (n, n) linear damping.
    """
    return matvec(damping_matrix(D, nu, D_lin), nu)


def restoring_force(
    W: Float[Array, ""],
    B: Float[Array, ""],
    r_g: Float[Array, " 3"],
    r_b: Float[Array, " 3"],
    eta: Float[Array, " 6"],
) -> Float[Array, " 6"]:
    """g(η) for weight W and buoyancy B (N) acting at r_g and r_b (m) (Fossen 2011, Eq. 4.6)."""
    phi, theta = eta[3], eta[4]
    sf, cf = jnp.sin(phi), jnp.cos(phi)
    st, ct = jnp.sin(theta), jnp.cos(theta)
    xg, yg, zg = r_g[0], r_g[1], r_g[2]
    xb, yb, zb = r_b[0], r_b[1], r_b[2]
    return jnp.stack(
        [
            (W - B) * st,
            -(W - B) * ct * sf,
            -(W - B) * ct * cf,
            -(yg * W - yb * B) * ct * cf + (zg * W - zb * B) * ct * sf,
            (zg * W - zb * B) * st + (xg * W - xb * B) * ct * cf,
            -(xg * W - xb * B) * ct * sf - (yg * W - yb * B) * st,
        ]
    )


def forward_dynamics(
    params: Vehicle | PlanarVehicle,
    eta: Float[Array, " k"],
    nu: Float[Array, " n"],
    tau: Float[Array, " n"],
) -> Float[Array, " n"]:
    """ν̇ = M⁻¹ (τ − C(ν)ν − d(ν) − g(η)).

    Args:
        params: a :class:`Vehicle` (ν of length 6, η of length 6) or a
            :class:`PlanarVehicle` (ν = (u, v, r), η = (x, y, ψ); no restoring term).
        eta: pose.
        nu: body velocity.
        tau: generalised force, N and N·m.
    Returns:
        ν̇ in m/s² and rad/s².
    """
    rhs = tau - coriolis_force(params.M, nu) - damping_force(params.D, nu, params.D_lin)
    if isinstance(params, Vehicle):
        rhs = rhs - restoring_force(params.W, params.B, params.r_g, params.r_b, eta)
    return jnp.linalg.solve(params.M, rhs)


def planar_accel(
    Minv: Float[Array, "3 3"], params: PlanarVehicle, nu: Float[Array, " 3"], cmd: Float[Array, " m"]
) -> Float[Array, " 3"]:
    """Planar ν̇ from thruster commands with a precomputed M⁻¹ (the simulator's hot path)."""
    tau = thruster_tau(params.thrusters, cmd)
    rhs = tau - coriolis_force(params.M, nu) - damping_force(params.D, nu, params.D_lin)
    return matvec(Minv, rhs)


def kinetic_energy(M: Float[Array, "n n"], nu: Float[Array, " n"]) -> Float[Array, ""]:
    """T = ½ νᵀ M ν, in J."""
    return 0.5 * jnp.dot(nu, matvec(M, nu))


# ----------------------------------------------------------- regressor (linear-in-φ) form
#
# The planar ν̇ is linear in a feature vector of (ν, n):
#     ν̇ = W φ(ν, n),  φ = [n|n|, n, ν, |ν_i| ν_k (9), ν_i ν_k for i ≤ k (6)]
# with W = M⁻¹ [A diag(g k_quad), A diag(g k_lin), -D_lin, -D_quad, -C_coef]. The
# simulator uses this form: one contraction per RK stage instead of several small
# reductions, i.e. one XLA kernel per stage. Asymmetric thrusters add the even part
# [n², |n|] of the thrust curve after [n|n|, n] (4m command features instead of 2m).

_PAIRS = tuple((i, k) for i in range(3) for k in range(i, 3))


def _xp(*arrays):
    """NumPy for NumPy inputs (no dispatch or compilation, for the fits' big sample tables), else jax.numpy."""
    return np if all(isinstance(a, np.ndarray) for a in arrays) else jnp


def command_features(cmd: Float[Array, "m ..."], asymmetric: bool = False) -> Float[Array, "c ..."]:
    """The command part of φ: [n|n|, n] (c = 2m), or [n|n|, n, n², |n|] (c = 4m) if ``asymmetric``."""
    a = abs(cmd)
    return _xp(cmd).concatenate([cmd * a, cmd, cmd * cmd, a] if asymmetric else [cmd * a, cmd])


def is_asymmetric(W: Float[Array, "3 f ..."], num_thrusters: int) -> bool:
    """Whether regressor weights W carry the asymmetric command features (f = 4m + 18)."""
    f = W.shape[1]
    if f not in (2 * num_thrusters + 18, 4 * num_thrusters + 18):
        raise ValueError(f"W has {f} features; {num_thrusters} thrusters need {2 * num_thrusters + 18} "
                         f"or {4 * num_thrusters + 18}")
    return f == 4 * num_thrusters + 18


def velocity_feature_rows(nu: Float[Array, "3 ..."]) -> list[Float[Array, "..."]]:
    """The rows of :func:`velocity_features`, as a list of element-wise expressions.

    Built from the rows u, v, r rather than by broadcasting ν, so that inside a fused
    kernel (the simulator's RK stages) every feature is a product of the stage's own
    rows and nothing is sliced out and computed a second time.
    """
    rows = [nu[0], nu[1], nu[2]]
    speed = [abs(x) for x in rows]
    return rows + [speed[i] * rows[k] for i in range(3) for k in range(3)] + [rows[i] * rows[k] for i, k in _PAIRS]


def velocity_features(nu: Float[Array, "3 ..."]) -> Float[Array, "18 ..."]:
    """The velocity part of φ: [ν, |ν_i| ν_k (9), ν_i ν_k for i ≤ k (6)]."""
    return _xp(nu).stack(velocity_feature_rows(nu))


def planar_features(nu: Float[Array, "3 ..."], cmd: Float[Array, "m ..."],
                    asymmetric: bool = False) -> Float[Array, "f ..."]:
    """φ(ν, n) = [command_features(n), velocity_features(ν)], length 2m + 18 (4m + 18 if ``asymmetric``).

    Trailing axes (...) are batch axes (the simulator puts contexts there, so every
    feature is a contiguous row that XLA:CPU vectorises). NumPy arrays in, NumPy out.
    """
    return _xp(nu, cmd).concatenate([command_features(cmd, asymmetric), velocity_features(nu)])


def thrust_feature_weights(thrusters: Thrusters) -> Float[Array, "dof c"]:
    """T such that ``T @ command_features(n, thrusters.asymmetric)`` is τ (N, N·m).

    For asymmetric thrusters the odd part of the thrust curve is the mean of the forward
    and reverse coefficients and the even part half their difference: for n ≥ 0 the
    two add up to the forward curve, for n < 0 to the reverse one.
    """
    t = thrusters
    if t.asymmetric:
        coef = [(t.k_quad + t.k_quad_reverse) / 2, (t.k_lin + t.k_lin_reverse) / 2,
                (t.k_quad - t.k_quad_reverse) / 2, (t.k_lin - t.k_lin_reverse) / 2]
    else:
        coef = [t.k_quad, t.k_lin]
    return jnp.concatenate([t.allocation * (t.gain * k)[..., None, :] for k in coef], axis=-1)


def planar_feature_weights(params: PlanarVehicle) -> Float[Array, "3 f"]:
    """W such that ``W @ planar_features(ν, n)`` equals the planar ν̇ (exactly)."""
    # d_a = Σ_i Σ_k D[i, a, k] |ν_i| ν_k  -> coefficient of |ν_i| ν_k in row a
    d_quad = jnp.transpose(params.D, (1, 0, 2)).reshape(3, 9)
    # C(ν)ν is a quadratic form in ν: read its coefficients off the (constant) Hessian
    H = jax.hessian(lambda nu: coriolis_force(params.M, nu))(jnp.zeros(3, params.M.dtype))
    c_coef = jnp.stack([H[:, i, k] * (0.5 if i == k else 1.0) for i, k in _PAIRS], axis=-1)
    forces = jnp.concatenate([thrust_feature_weights(params.thrusters), -params.D_lin, -d_quad, -c_coef], axis=1)
    return jnp.linalg.solve(params.M, forces)


def planar_accel_features(W: Float[Array, "3 f"], nu: Float[Array, " 3"], cmd: Float[Array, " m"]):
    """Planar ν̇ = W φ(ν, n), with φ's command part chosen by W's width (:func:`is_asymmetric`)."""
    return matvec(W, planar_features(nu, cmd, is_asymmetric(W, cmd.shape[0])))
