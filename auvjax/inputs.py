"""Excitation signals: phase-continuous sinusoids with randomly redrawn periods.

Each thruster j of each context gets n_j(t) = a_j sin φ_j(t), where the period T is
drawn from U[period_min, period_max] and drawn again every ``segment_s`` seconds
(the paper: U[20, 70] s, every 1000 s). The phase φ is integrated analytically,
so the command is continuous across segment boundaries (only its slope changes).

Draws come from ``numpy.random.default_rng([seed, STREAM, context])``: context k's
signal depends only on (seed, k), so the first ten contexts of a 100-context set
equal a 10-context set with the same seed.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from flax import struct
from jaxtyping import Array, Float

from auvjax.errors import ConfigError

INPUT_STREAM = 2  # distinguishes input draws from context draws for the same seed


@struct.dataclass
class SineExcitation:
    """Parameters of a piecewise-period sinusoidal excitation.

    Attributes:
        amplitude: (n,) command amplitude per thruster.
        period: (S, n) period of each segment, s.
        phase0: (S, n) phase at each segment's start, rad.
        segment_s: segment length, s (static).
    """

    amplitude: Float[Array, " n"]
    period: Float[Array, "S n"]
    phase0: Float[Array, "S n"]
    segment_s: float = struct.field(pytree_node=False, default=1000.0)


def draw_excitation(
    seed: int,
    context: int,
    num_thrusters: int,
    duration_s: float,
    amplitude: float | Float[Array, " n"],
    period_range_s: tuple[float, float] = (20.0, 70.0),
    segment_s: float = 1000.0,
) -> SineExcitation:
    """Draw the excitation of one context (NumPy arrays inside, deterministic in seed)."""
    lo, hi = float(period_range_s[0]), float(period_range_s[1])
    if not 0 < lo <= hi:
        raise ConfigError(f"period range must satisfy 0 < min <= max, got [{lo}, {hi}]")
    if segment_s <= 0:
        raise ConfigError(f"period segment length must be positive, got {segment_s}")
    num_segments = max(1, math.ceil(duration_s / segment_s))
    rng = np.random.default_rng([seed, INPUT_STREAM, context])
    period = rng.uniform(lo, hi, size=(num_segments, num_thrusters))
    start_phase = rng.uniform(0.0, 2.0 * np.pi, size=num_thrusters)
    # phase continuity: φ at the start of segment s is φ0 + Σ_{s'<s} 2π segment_s / T_s'
    increments = 2.0 * np.pi * segment_s / period
    phase0 = start_phase + np.concatenate([np.zeros((1, num_thrusters)), np.cumsum(increments, 0)[:-1]])
    amp = np.broadcast_to(np.asarray(amplitude, float), (num_thrusters,)).copy()
    return SineExcitation(amplitude=amp, period=period, phase0=np.mod(phase0, 2.0 * np.pi),
                          segment_s=float(segment_s))


def draw_excitations(
    seed: int, num_contexts: int, num_thrusters: int, duration_s: float, **kwargs
) -> SineExcitation:
    """Stack :func:`draw_excitation` for contexts 0..num_contexts-1 along a leading axis."""
    parts = [draw_excitation(seed, k, num_thrusters, duration_s, **kwargs) for k in range(num_contexts)]
    return SineExcitation(
        amplitude=np.stack([p.amplitude for p in parts]),
        period=np.stack([p.period for p in parts]),
        phase0=np.stack([p.phase0 for p in parts]),
        segment_s=parts[0].segment_s,
    )


def command(exc: SineExcitation, t: Float[Array, ""]) -> Float[Array, " n"]:
    """Thruster commands at time t (s) for one context."""
    S = exc.period.shape[0]
    seg = jnp.clip(jnp.floor(t / exc.segment_s).astype(jnp.int32), 0, S - 1)
    local = t - seg * exc.segment_s
    phase = exc.phase0[seg] + 2.0 * jnp.pi * local / exc.period[seg]
    return exc.amplitude * jnp.sin(phase)
