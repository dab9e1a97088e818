"""Thruster model: command -> thrust -> generalised force τ.

thrust_j = gain_j (k_quad_j n_j |n_j| + k_lin_j n_j),   τ = A thrust,

with n_j the command (vehicle-specific units), thrust in N, and A the allocation
matrix built from the thruster geometry (:func:`auvjax.vehicle.allocation_matrix`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from auvjax.vehicle import Thrusters


def thruster_force(thrusters: Thrusters, cmd: Float[Array, "... n"]) -> Float[Array, "... n"]:
    """Thrust of each thruster (N) for commands ``cmd`` (same trailing shape)."""
    return thrusters.gain * (thrusters.k_quad * cmd * jnp.abs(cmd) + thrusters.k_lin * cmd)


def thruster_tau(thrusters: Thrusters, cmd: Float[Array, "... n"]) -> Float[Array, "... dof"]:
    """Generalised force τ = A thrust (N, N·m) for commands ``cmd``."""
    f = thruster_force(thrusters, cmd)
    return jnp.sum(thrusters.allocation * f[..., None, :], axis=-1)
