"""The context table (the paper's Table I) and its batched parameter pytrees.

| class | context                                   |
|-------|-------------------------------------------|
| 0     | nominal                                   |
| 1     | thruster 1 damaged (gain × damage_factor) |
| 2     | damping change in surge                   |
| 3     | thruster 1 broken (gain 0)                |
| 4     | damping change in yaw                     |
| 5-7   | random damping change                     |
| 8-9   | random thruster configuration             |
| 10+   | alternately random damping / thrusters    |

Damping is changed by a congruence D_i -> S D_i S, D_lin -> S D_lin S with
S = diag(√s) over (surge, sway, yaw): diagonal damping of a degree of freedom is
multiplied exactly by its factor s, and positive semi-definiteness (dissipation)
is preserved. "Random" factors are drawn from U[random_range] (the paper: [0.5, 3])
with ``numpy.random.default_rng([seed, CONTEXT_STREAM, k])``, so context k depends
only on (seed, k).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from auvjax.errors import ConfigError
from auvjax.vehicle import PLANAR_DOF, PlanarVehicle, Vehicle, command_names, planar_inert

CONTEXT_STREAM = 1
PLANAR_NAMES = ("surge", "sway", "yaw")


@dataclass(frozen=True)
class ContextSpec:
    """One context: a label, a readable description and the factors applied to nominal.

    Attributes:
        label: class index.
        kind: nominal | thruster_damaged | thruster_broken | damping_surge |
            damping_yaw | random_damping | random_thruster.
        description: human-readable text, stored in datasets.
        damping_scale: factor per planar DOF (surge, sway, yaw).
        thruster_gain: gain multiplier per thruster.
    """

    label: int
    kind: str
    description: str
    damping_scale: tuple[float, float, float]
    thruster_gain: tuple[float, ...]


def _fmt(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.3f}" for v in values)


def context_spec(
    k: int,
    num_thrusters: int,
    seed: int = 0,
    damage_factor: float = 0.5,
    damping_factor: float = 2.0,
    random_range: tuple[float, float] = (0.5, 3.0),
) -> ContextSpec:
    """The k-th context of the table."""
    ones_d, ones_t = (1.0, 1.0, 1.0), (1.0,) * num_thrusters
    lo, hi = random_range
    rng = np.random.default_rng([seed, CONTEXT_STREAM, k])
    if k == 0:
        return ContextSpec(0, "nominal", "nominal", ones_d, ones_t)
    if k == 1:
        g = (damage_factor,) + ones_t[1:]
        return ContextSpec(1, "thruster_damaged", f"thruster 1 damaged (gain {damage_factor:g})", ones_d, g)
    if k == 2:
        return ContextSpec(2, "damping_surge", f"surge damping x{damping_factor:g}",
                           (damping_factor, 1.0, 1.0), ones_t)
    if k == 3:
        return ContextSpec(3, "thruster_broken", "thruster 1 broken (no thrust)", ones_d,
                           (0.0,) + ones_t[1:])
    if k == 4:
        return ContextSpec(4, "damping_yaw", f"yaw damping x{damping_factor:g}",
                           (1.0, 1.0, damping_factor), ones_t)
    random_damping = 5 <= k <= 7 or (k >= 10 and k % 2 == 0)
    if random_damping:
        s = tuple(float(x) for x in rng.uniform(lo, hi, 3))
        return ContextSpec(k, "random_damping", f"random damping x({_fmt(s)}) (surge, sway, yaw)", s, ones_t)
    g = tuple(float(x) for x in rng.uniform(lo, hi, num_thrusters))
    return ContextSpec(k, "random_thruster", f"random thruster gains x({_fmt(g)})", ones_d, g)


def context_table(num_contexts: int, num_thrusters: int, seed: int = 0, **kwargs) -> list[ContextSpec]:
    """Contexts 0..num_contexts-1 (see the module table)."""
    if num_contexts < 1:
        raise ConfigError(f"num_contexts must be at least 1, got {num_contexts}")
    if num_thrusters < 1:
        raise ConfigError("the vehicle needs at least one thruster")
    lo, hi = kwargs.get("random_range", (0.5, 3.0))
    if not 0 < lo <= hi:
        raise ConfigError(f"random factor range must satisfy 0 < low <= high, got [{lo}, {hi}]")
    if kwargs.get("damage_factor", 0.5) < 0 or kwargs.get("damping_factor", 2.0) <= 0:
        raise ConfigError("damage_factor must be >= 0 and damping_factor > 0")
    return [context_spec(k, num_thrusters, seed, **kwargs) for k in range(num_contexts)]


def apply_context(params: PlanarVehicle | Vehicle, spec: ContextSpec) -> PlanarVehicle | Vehicle:
    """Nominal parameters changed as ``spec`` says (a planar or a 6-DOF vehicle)."""
    s = np.asarray(spec.damping_scale, float)
    if isinstance(params, Vehicle):
        full = np.ones(6)
        full[list(PLANAR_DOF)] = s
        s = full
    root = jnp.sqrt(jnp.asarray(s))
    S = root[:, None] * root[None, :]
    gain = jnp.asarray(spec.thruster_gain, float)
    if gain.shape != params.thrusters.gain.shape:
        raise ConfigError(f"context {spec.label}: {gain.shape[0]} thruster gains for "
                          f"{params.thrusters.gain.shape[0]} thrusters")
    return params.replace(
        D=params.D * S[None],
        D_lin=params.D_lin * S,
        thrusters=params.thrusters.replace(gain=params.thrusters.gain * gain),
    )


def stack_contexts(params: PlanarVehicle | Vehicle, specs: Sequence[ContextSpec]):
    """One parameter pytree with a leading context axis, one entry per spec."""
    parts = [apply_context(params, s) for s in specs]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *parts)


def check_distinct_contexts(planar: PlanarVehicle, specs: Sequence[ContextSpec]) -> None:
    """A ConfigError where two contexts of ``specs`` would be one planar vehicle for
    ``planar`` (the nominal vehicle): the same damping and the same force from every thruster,
    so that no gate could tell them apart (thruster 1 damaged where it gives no planar force,
    a ``damage_factor`` or ``damping_factor`` of 1)."""
    inert = planar_inert(planar)
    key = lambda s: (np.asarray(s.damping_scale), np.where(inert, 1.0, np.asarray(s.thruster_gain)))  # noqa: E731
    keys = [key(s) for s in specs]
    for j in range(1, len(specs)):
        for i in range(j):
            if not all(np.array_equal(a, b) for a, b in zip(keys[i], keys[j])):
                continue
            names = command_names(planar)
            if specs[i].thruster_gain != specs[j].thruster_gain:  # (differing where they push nothing)
                why = (f"thrusters {[names[k] for k in np.flatnonzero(inert)]} give no surge, sway or yaw force, and "
                       "the table damages thruster 1: list a thruster that does first")
            else:
                why = "a data.damage_factor or data.damping_factor of 1 changes nothing"
            raise ConfigError(f"contexts {i} ({specs[i].description}) and {j} ({specs[j].description}) are one "
                              f"planar vehicle, which no gate can tell apart: {why}")
