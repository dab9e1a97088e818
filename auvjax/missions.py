"""Missions with a context switch, and the online-detection metrics.

A mission runs context ``before`` (the nominal vehicle by default) until a random
switch time, then context ``after`` (drawn from the other contexts of the dataset's
table) from the state the vehicle has reached: the trajectory is continuous, only the
parameters jump. Commands are the datasets' sinusoids (periods ~U[20, 70] s redrawn
every ``period_hold_s``), from a seed stream that no dataset uses.

Detection (``k`` consecutive confident samples): a sample votes for its argmax
context when that context's probability is at least ``min_prob`` (0: always); a less
confident sample votes for nothing and breaks every run.

* **delay** — from the switch to the first sample at which the new context has had
  the vote for k consecutive samples, all after the switch (at least (k-1)·dt); a
  mission whose switch is never detected counts as missed.
* **false switch** — the declared context (the last argmax held for k samples)
  changes while the truth does not: before the switch, or after the detection.
  Changes between the switch and its detection (to a wrong context) are reported
  as ``wrong_detections``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from auvjax.config import DataConfig
from auvjax.contexts import stack_contexts
from auvjax.errors import ConfigError
from auvjax.generate import data_contexts, dataset_columns
from auvjax.inputs import SineExcitation, draw_excitation
from auvjax.simulate import simulate
from auvjax.vehicle import Vehicle, command_names, to_planar

MISSION_STREAM = 1_000_000  # excitation "context" indices of missions: far from any dataset's


@dataclass
class Missions:
    """Simulated switch missions.

    Attributes:
        X: (M, T, f) features (``feature_names``) in physical units.
        t: (T,) time, s.
        switch: (M,) index of the first sample in the new context.
        before, after: (M,) context labels before and after the switch.
    """

    X: np.ndarray
    t: np.ndarray
    switch: np.ndarray
    before: np.ndarray
    after: np.ndarray
    feature_names: list[str]

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def resegment(exc: SineExcitation, segment_s: float) -> SineExcitation:
    """The same signal with shorter period segments (``segment_s`` divides the old length)."""
    ratio = exc.segment_s / segment_s
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"segment {segment_s} s does not divide {exc.segment_s} s")
    r = int(round(ratio))
    period = np.repeat(np.asarray(exc.period), r, axis=-2)
    local = (np.arange(period.shape[-2]) % r) * segment_s
    phase = np.repeat(np.asarray(exc.phase0), r, axis=-2) + 2 * np.pi * local[:, None] / period
    return SineExcitation(amplitude=np.asarray(exc.amplitude), period=period, phase0=np.mod(phase, 2 * np.pi),
                          segment_s=float(segment_s))


def check_missions(num_missions: int, duration_s: float, switch_range_s: Sequence[float], num_classes: int,
                   names: Sequence[str] = ("num_missions", "duration_s", "switch_range_s")) -> None:
    """Raise ``ConfigError`` unless :func:`simulate_missions` can make these missions
    (``names``: what the message calls the three settings, e.g. a config's keys)."""
    count, duration, switch = names
    if num_classes < 2:
        raise ConfigError("switch missions need at least 2 contexts")
    if int(num_missions) < 1:
        raise ConfigError(f"{count} must be >= 1, got {num_missions}")
    if not duration_s > 0:
        raise ConfigError(f"{duration} must be positive, got {duration_s}")
    if len(switch_range_s) != 2 or not 0 < switch_range_s[0] <= switch_range_s[1] < duration_s:
        raise ConfigError(f"{switch} must be [low, high] with 0 < low <= high < {duration} ({duration_s}), "
                          f"got {list(switch_range_s)}")


def simulate_missions(vehicle: Vehicle, data: DataConfig, *, num_missions: int = 20, duration_s: float = 2000.0,
                      switch_range_s: tuple[float, float] = (500.0, 1500.0), num_classes: int | None = None,
                      before: int | None = 0, seed: int = 0, progress: bool = False) -> Missions:
    """``num_missions`` missions of ``duration_s`` with one switch each (see the module docstring).

    ``before=None`` draws the first context too; the new context is always a different
    one of the first ``num_classes`` contexts of the dataset's table.
    """
    data.validate()
    K = int(num_classes or data.num_contexts)
    check_missions(num_missions, duration_s, switch_range_s, K)
    lo, hi = switch_range_s
    planar = to_planar(vehicle)
    n = planar.thrusters.num_thrusters
    specs = data_contexts(data, vehicle, K)
    rng = np.random.default_rng([seed, MISSION_STREAM])
    a = np.full(num_missions, before) if before is not None else rng.integers(0, K, num_missions)
    b = (a + rng.integers(1, K, num_missions)) % K  # uniform over the other contexts
    dt = 1.0 / data.sample_rate_hz
    T = int(round(duration_s * data.sample_rate_hz))
    ks = np.round(rng.uniform(lo, hi, num_missions) / dt).astype(int)

    # one-sample segments: the second leg starts its commands anywhere in the first's
    parts = [resegment(draw_excitation(data.seed, MISSION_STREAM + seed * 10_000 + m, n, duration_s,
                                       amplitude=data.amplitude, period_range_s=tuple(data.period_range_s),
                                       segment_s=data.period_hold_s), dt) for m in range(num_missions)]
    S = min(p.period.shape[0] for p in parts)
    exc1 = SineExcitation(amplitude=np.stack([p.amplitude for p in parts]),
                          period=np.stack([p.period[:S] for p in parts]),
                          phase0=np.stack([p.phase0[:S] for p in parts]), segment_s=dt)
    shift = lambda x: np.stack([np.concatenate([x[m, k:], np.repeat(x[m, -1:], k, 0)]) for m, k in enumerate(ks)])  # noqa: E731
    exc2 = SineExcitation(amplitude=exc1.amplitude, period=shift(exc1.period), phase0=shift(exc1.phase0),
                          segment_s=dt)
    # one chunk length for both legs and every mission length: one compiled program
    kw = dict(solver=data.solver, substeps=data.substeps, chunk_samples=1000, fixed_chunk=True, progress=progress)
    leg1 = simulate(stack_contexts(planar, [specs[i] for i in a]), exc1, duration_s, data.sample_rate_hz,
                    descriptions=[f"mission {m}: {specs[i].description}" for m, i in enumerate(a)], **kw)
    y0 = np.concatenate([leg1.nu, leg1.eta], -1)[np.arange(num_missions), ks]
    T2 = T - int(ks.min())
    leg2 = simulate(stack_contexts(planar, [specs[i] for i in b]), exc2, T2 * dt, data.sample_rate_hz,
                    y0=jnp.asarray(y0), descriptions=[f"mission {m}: {specs[i].description}" for m, i in enumerate(b)],
                    **kw)
    cols = dataset_columns(command_names(vehicle))
    idx = [cols.index(f) for f in data.features]

    def states(sim):
        return np.concatenate([sim.nu, sim.nu_dot, sim.eta, sim.cmd, sim.tau], axis=-1)[..., idx]

    s1, s2 = states(leg1), states(leg2)
    X = np.stack([np.concatenate([s1[m, :k], s2[m, :T - k]]) for m, k in enumerate(ks)])
    return Missions(X=X, t=np.arange(T) * dt, switch=ks, before=a, after=b, feature_names=list(data.features))


UNDECIDED = -1  # the vote of a sample whose argmax probability is below min_prob


def check_rule(k: int = 1, min_prob: float = 0.0, prefix: str = "") -> None:
    """Raise ``ConfigError`` unless the declaration rule is valid: k ≥ 1, 0 ≤ min_prob < 1
    (``prefix`` names the config group in the message)."""
    if int(k) < 1:
        raise ConfigError(f"{prefix}k must be >= 1, got {k}")
    if not 0.0 <= float(min_prob) < 1.0:
        raise ConfigError(f"{prefix}min_prob must be in [0, 1), got {min_prob}")


def votes(probs: np.ndarray, min_prob: float = 0.0) -> np.ndarray:
    """Per-sample votes (..., T) of probabilities (..., T, K): the argmax context, or
    ``UNDECIDED`` where its probability is below ``min_prob``."""
    check_rule(min_prob=min_prob)
    return np.where(probs.max(-1) >= min_prob, probs.argmax(-1), UNDECIDED)


def declared_changes(labels: np.ndarray, k: int) -> list[tuple[int, int]]:
    """(sample, new context) each time the vote held for k samples differs from the last
    context declared; the first declaration is not a change, ``UNDECIDED`` is never declared."""
    events, declared, run_label, run_len = [], None, None, 0
    for t, a in enumerate(np.asarray(labels).tolist()):
        run_len = run_len + 1 if a == run_label else 1
        run_label = a
        if run_len == k and a != declared and a != UNDECIDED:
            if declared is not None:
                events.append((t, a))
            declared = a
    return events


def detection_metrics(probs: np.ndarray, missions: Missions, k: int = 10, min_prob: float = 0.0) -> dict:
    """Delays and false switches of a gate's probabilities (M, T, K) over the missions,
    declaring after ``k`` consecutive votes of probability ≥ ``min_prob``."""
    check_rule(k, min_prob)
    M, T = missions.X.shape[:2]
    if np.ndim(probs) != 3 or np.shape(probs)[:2] != (M, T):
        raise ConfigError(f"probs must be (missions, time, classes) = ({M}, {T}, K) for these missions, "
                          f"got shape {np.shape(probs)}")
    dt = missions.dt
    labels = votes(probs, min_prob)
    per, delays, false_count, wrong, observed = [], [], 0, 0, 0.0
    T = labels.shape[1]
    for m in range(labels.shape[0]):
        s, b = int(missions.switch[m]), int(missions.after[m])
        hit = (labels[m] == b).astype(int)
        run = np.convolve(hit[s:], np.ones(k, int), "full")[:T - s]  # samples of b among the last k
        found = np.flatnonzero(run == k)
        detect = s + int(found[0]) if len(found) else None
        events = declared_changes(labels[m], k)
        quiet = [e for e in events if e[0] < s or (detect is not None and e[0] > detect)]
        wrong_m = [e for e in events if s <= e[0] and (detect is None or e[0] < detect) and e[1] != b]
        false_count += len(quiet)
        wrong += len(wrong_m)
        observed += (s + (T - 1 - detect if detect is not None else 0)) * dt
        delay = (detect - s) * dt if detect is not None else None
        if delay is not None:
            delays.append(delay)
        per.append({"switch_s": s * dt, "before": int(missions.before[m]), "after": b, "delay_s": delay,
                    "false_switches": len(quiet), "wrong_detections": len(wrong_m)})
    d = np.asarray(delays)
    return {
        "median_delay_s": float(np.median(d)) if len(d) else None,
        "p90_delay_s": float(np.percentile(d, 90)) if len(d) else None,
        "missed": int(labels.shape[0] - len(d)),
        "false_switches_per_10000s": float(false_count / observed * 1e4) if observed > 0 else None,
        "false_switches": int(false_count),
        "wrong_detections": int(wrong),
        "observed_no_change_s": float(observed),
        "k": int(k),
        "min_prob": float(min_prob),
        "missions": per,
    }


SUMMARY_KEYS = ("median_delay_s", "p90_delay_s", "missed", "false_switches_per_10000s")


def calibrate_rule(probs: np.ndarray, missions: Missions, ks, min_probs,
                   max_false_per_10000s: float = 1.0) -> dict:
    """The declaration rule (k, min_prob) of the grid with the shortest median delay among
    those that miss no switch and stay within ``max_false_per_10000s``; when none does,
    the one with the fewest false switches (then the shortest delay).

    ``probs`` and ``missions`` must not be the ones the rule is then scored on: a rule
    picked on the evaluation missions would be tuned on the test set.

    Returns:
        ``{"k", "min_prob", "met": bool, "grid": [{"k", "min_prob", SUMMARY_KEYS...}]}``.
    """
    if not ks or not min_probs:
        raise ConfigError("the calibration grid needs at least one k and one min_prob")
    grid = []
    for k in sorted({int(k) for k in ks}):
        for p in sorted({float(p) for p in min_probs}):
            m = detection_metrics(probs, missions, k, p)
            grid.append({"k": k, "min_prob": p, **{key: m[key] for key in SUMMARY_KEYS}})

    def delay(g):
        return g["median_delay_s"] if g["median_delay_s"] is not None else float("inf")

    ok = [g for g in grid if g["missed"] == 0 and g["false_switches_per_10000s"] <= max_false_per_10000s]
    best = (min(ok, key=lambda g: (delay(g), g["k"], g["min_prob"])) if ok else
            min(grid, key=lambda g: (g["missed"], g["false_switches_per_10000s"], delay(g))))
    return {"k": best["k"], "min_prob": best["min_prob"], "met": bool(ok),
            "max_false_per_10000s": float(max_false_per_10000s), "grid": grid}
