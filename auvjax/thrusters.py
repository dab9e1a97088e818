"""Thruster model: command -> thrust -> generalised force τ.

thrust_j = gain_j (k_quad_j n_j |n_j| + k_lin_j n_j),   τ = A thrust,

(for n_j < 0 an asymmetric thruster uses k_quad_reverse_j and k_lin_reverse_j instead),
with n_j the command (vehicle-specific units), thrust in N, and A the allocation
matrix built from the thruster geometry (:func:`auvjax.vehicle.allocation_matrix`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from auvjax.vehicle import Thrusters


def thruster_force(thrusters: Thrusters, cmd: Float[Array, "... n"]) -> Float[Array, "... n"]:
    """Thrust of each thruster (N) for commands ``cmd`` (same trailing shape)."""
    t = thrusters
    if t.asymmetric:
        forward = cmd >= 0
        k_quad, k_lin = jnp.where(forward, t.k_quad, t.k_quad_reverse), jnp.where(forward, t.k_lin, t.k_lin_reverse)
    else:
        k_quad, k_lin = t.k_quad, t.k_lin
    return t.gain * (k_quad * cmd * jnp.abs(cmd) + k_lin * cmd)


def thruster_tau(thrusters: Thrusters, cmd: Float[Array, "... n"]) -> Float[Array, "... dof"]:
    """Generalised force τ = A thrust (N, N·m) for commands ``cmd``."""
    f = thruster_force(thrusters, cmd)
    return jnp.sum(thrusters.allocation * f[..., None, :], axis=-1)
