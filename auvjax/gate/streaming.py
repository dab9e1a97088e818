"""Streaming gates: context probabilities at every sample of a live stream, O(1) per step.

* A recurrent gate (``lstm``, ``light_lstm``) carries its LSTM state from step to
  step: no re-windowing. Started from zeros, its output after l steps equals the
  window gate's output on those l samples (tested).
* The physics-residual gate keeps one exponentially forgotten log-likelihood per
  context, S_c ← λ S_c + log p(x_t | c) with λ = exp(-dt / memory_s); each step's
  log-likelihood is floored at ``-max_step_nll`` so that one outlier cannot swamp
  the evidence.

A window-trained LSTM only ever saw l samples from a zero state; streamed over a
whole mission, its state drifts into regions it was never trained on.
:func:`train_streaming_gate` trains the same network for the stream instead: on
simulated missions that switch context, with a cross-entropy loss at every step
(``per_step`` head), so it learns to forget the old context. The result is an
ordinary gate (its last-step output classifies windows too).

An :class:`auvjax.gate.Ensemble` of such gates streams too: each member carries its state,
and each step combines their probabilities by the ensemble's own rule.

All expose ``init(batch) -> state``, ``step(state, x) -> (state, probs)`` (x: (B, f)
raw features in physical units, jitted) and ``run(X) -> probs`` for whole recorded
streams (B, T, f) -> (B, T, K), a ``lax.scan`` over the same step.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvjax.errors import GateError
from auvjax.gate import PROBA_FLOOR, Ensemble, Gate
from auvjax.gate.models import ARCHITECTURES, TEMPORAL, LSTMStep, build_model
from auvjax.gate.residual import log_likelihood
from auvjax.gate.train import TrainConfig, train_network
from auvjax.missions import simulate_missions
from auvjax.windows import Scaler, add_noise


class StreamingGate:
    """Base class: subclasses define ``init`` and ``_step`` (pure, jittable)."""

    num_classes: int
    num_features: int

    def __init__(self):
        self.step = jax.jit(self._step)
        self._run = jax.jit(lambda state, X: jax.lax.scan(self._step, state, jnp.swapaxes(X, 0, 1)))

    def init(self, batch: int = 1) -> Any:
        raise NotImplementedError

    def _step(self, state, x):
        raise NotImplementedError

    def run(self, X: np.ndarray) -> np.ndarray:
        """Probabilities (B, T, K) of recorded streams X (B, T, f), from a fresh state."""
        X = np.asarray(X, float)
        if X.ndim != 3 or X.shape[-1] != self.num_features:
            raise GateError(f"streams must have shape (batch, time, {self.num_features}), got {X.shape}")
        if not np.isfinite(X).all():  # one NaN would stay in a recurrent state for the rest of the stream
            b, t, f = np.argwhere(~np.isfinite(X))[0]
            raise GateError(f"streams contain NaN or inf (stream {b}, step {t}, feature {f})")
        _, probs = self._run(self.init(X.shape[0]), jnp.asarray(X))
        return np.asarray(jnp.swapaxes(probs, 0, 1))

    def step_latency_us(self, repeats: int = 2000, seed: int = 0) -> dict[str, float]:
        """Wall time of one jitted single-stream step (batch 1), µs: median and p99."""
        x = jnp.asarray(np.random.default_rng(seed).normal(size=(1, self.num_features)))
        state = self.init(1)
        state, p = self.step(state, x)  # compile
        jax.block_until_ready(p)
        times = np.empty(repeats)
        for i in range(repeats):
            t0 = time.perf_counter()
            state, p = self.step(state, x)
            jax.block_until_ready(p)
            times[i] = time.perf_counter() - t0
        return {"median": float(np.median(times) * 1e6), "p99": float(np.percentile(times, 99) * 1e6)}


class StreamingLSTM(StreamingGate):
    """A trained ``lstm`` / ``light_lstm`` gate run one sample at a time."""

    def __init__(self, gate):
        if gate.model not in TEMPORAL:
            raise GateError(f"only recurrent gates stream with a carried state; got {gate.model!r}")
        spec = {**ARCHITECTURES[gate.model], **gate.model_kwargs}
        readout = spec.pop("readout", "last")
        if readout != "last":  # a carried state has no window to average over
            raise GateError(f"a gate with readout={readout!r} classifies whole windows; "
                            f"only readout='last' streams with a carried state")
        spec.pop("cls")
        spec.pop("unroll", None)
        spec.pop("remat", None)  # (training only)
        self.hidden = tuple(spec["hidden"])
        self.net = LSTMStep(num_classes=gate.num_classes, **spec)
        self.params = gate.params
        self.mean = jnp.asarray(gate.scaler.mean, jnp.float32)
        self.std = jnp.asarray(gate.scaler.std, jnp.float32)
        self.num_classes, self.num_features = gate.num_classes, gate.num_features
        super().__init__()

    def init(self, batch: int = 1):
        return tuple((jnp.zeros((batch, n), jnp.float32), jnp.zeros((batch, n), jnp.float32))
                     for n in self.hidden)

    def _step(self, state, x):
        z = (x.astype(jnp.float32) - self.mean) / self.std
        state, logits = self.net.apply({"params": self.params}, state, z)
        return state, jax.nn.softmax(logits, axis=-1)


class StreamingResidual(StreamingGate):
    """The physics-residual gate with exponential forgetting (see the module docstring)."""

    def __init__(self, gate, memory_s: float = 20.0, dt: float = 1.0, max_step_nll: float = 25.0):
        if gate.model != "residual":
            raise GateError(f"expected a residual gate, got {gate.model!r}")
        if not memory_s > 0 or not dt > 0:
            raise GateError(f"memory_s and dt must be positive, got {memory_s}, {dt}")
        e = gate.estimator.experts
        self.W, self.sigma = jnp.asarray(e.W), jnp.asarray(e.sigma)
        self.idx = tuple(jnp.asarray(i) for i in (e.nu_idx, e.acc_idx, e.cmd_idx))
        self.lam = float(np.exp(-dt / memory_s))
        self.max_step_nll = float(max_step_nll)
        self.num_classes, self.num_features = e.num_classes, gate.num_features
        super().__init__()

    def init(self, batch: int = 1):
        return jnp.zeros((batch, self.num_classes))

    def _step(self, state, x):
        nu, acc, cmd = (x[:, i] for i in self.idx)
        ll = log_likelihood(self.W, self.sigma, nu, acc, cmd)
        state = self.lam * state + jnp.maximum(ll, -self.max_step_nll)
        return state, jax.nn.softmax(state, axis=-1)


class StreamingEnsemble(StreamingGate):
    """An :class:`auvjax.gate.Ensemble` streamed: each member carries its own state, and each
    step's probabilities are the members' normalised geometric mean (the softmax of their mean
    log-probability, a zero taken as ``PROBA_FLOOR``), the rule of :meth:`Ensemble.predict_proba`; so
    after l steps from zero states the stream's output is the ensemble's on those l samples.
    ``kwargs`` go to every member (:func:`streaming_gate`)."""

    def __init__(self, ensemble, **kwargs):
        self.members = [streaming_gate(g, **kwargs) for g in ensemble.gates]
        self.num_classes, self.num_features = ensemble.num_classes, ensemble.num_features
        super().__init__()

    def init(self, batch: int = 1):
        return tuple(m.init(batch) for m in self.members)

    def _step(self, state, x):
        out = [m._step(s, x) for m, s in zip(self.members, state)]
        log_p = jnp.mean(jnp.stack([jnp.log(jnp.clip(p, PROBA_FLOOR, None)) for _, p in out]), axis=0)
        return tuple(s for s, _ in out), jax.nn.softmax(log_p, axis=-1)


def streaming_gate(gate, **kwargs) -> StreamingGate:
    """The streaming form of a trained gate (recurrent or residual) or of an ensemble of them."""
    if isinstance(gate, Ensemble):
        return StreamingEnsemble(gate, **kwargs)
    if gate.model == "residual":
        return StreamingResidual(gate, **kwargs)
    if kwargs:
        raise GateError(f"options {sorted(kwargs)} apply to the residual gate only")
    return StreamingLSTM(gate)


def train_streaming_gate(vehicle, data, model: str = "light_lstm", train=None, *, num_missions: int = 1200,
                         val_missions: int = 200, mission_s: float = 600.0,
                         switch_range_s: tuple[float, float] = (100.0, 500.0), num_classes: int | None = None,
                         noise_std=0.0, seed: int = 1000, workdir=None, init_gate: Gate | None = None):
    """A recurrent gate trained on switch missions with a per-step loss (see the module docstring).

    Training and validation missions start in a random context and switch once to
    another; their seeds (``seed``, ``seed + 1``) differ from the monitor's evaluation
    missions (seed 0). ``init_gate`` (a trained window gate of the same model and
    classes) is fine-tuned instead of starting from scratch; its scaler is kept.
    Returns a :class:`auvjax.gate.Gate`.
    """
    if model not in TEMPORAL:
        raise GateError(f"streaming training needs a recurrent model, got {model!r}")
    K = int(num_classes or data.num_contexts)
    if init_gate is not None and (init_gate.model != model or init_gate.num_classes != K):
        raise GateError(f"init_gate is a {init_gate.num_classes}-class {init_gate.model} gate; "
                        f"the stream gate is a {K}-class {model}")
    train = train or TrainConfig()
    t0 = time.perf_counter()
    sets = []
    for i, n in enumerate((num_missions, val_missions)):
        ms = simulate_missions(vehicle, data, num_missions=n, duration_s=mission_s, switch_range_s=switch_range_s,
                               num_classes=num_classes, before=None, seed=seed + i)
        y = np.where(np.arange(ms.X.shape[1])[None] < ms.switch[:, None], ms.before[:, None], ms.after[:, None])
        sets.append((add_noise(ms.X, noise_std, seed + 10 + i), y.astype(np.int64)))
    (X, y), (Xv, yv) = sets
    scaler = Scaler.fit(X) if init_gate is None else init_gate.scaler
    net = build_model(model, K, per_step=True)
    params, hist = train_network(net, scaler(X), y, scaler(Xv), yv, train, workdir=workdir,
                                 desc=f"training {model} on missions",
                                 init_params=None if init_gate is None else init_gate.params)
    info = {"train": dataclasses.asdict(train), "training": "stream", "missions": num_missions, "mission_s": mission_s,
            "fine_tuned": init_gate is not None, "feature_names": list(data.features)}
    return Gate(model, K, scaler, build_model(model, K), params=params, history=hist, info=info,
                train_time_s=time.perf_counter() - t0 + hist.restored_s)
