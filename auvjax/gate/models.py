"""Flax models of the context gate (the paper's architectures).

| model      | layers                                                        | params (9 f, 3 classes) |
|------------|---------------------------------------------------------------|-------------------------|
| lstm       | LSTM(128) → LSTM(256) → Dense(512)+drop 0.5 → Dense(128)+drop 0.5 → softmax | 662,531 |
| light_lstm | LSTM(16) → LSTM(32) → Dense(256)+drop 0.5 → softmax           | 17,155                  |
| mlp        | Dense 256 → 512 → 128 (ReLU, drop 0.5) → softmax (per sample) | 201,098 (10 classes)    |

LSTM cells have one bias per gate (Keras-style counts, as the paper's), and the
recurrent stack's last hidden state feeds the dense head. Models return logits;
softmax is applied in the loss and in ``predict_proba`` (there in NumPy float64). The
networks run in float32.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from auvjax.errors import GateError


def batch_draw(sample, shape: tuple[int, ...], batch_axis: str | None) -> jax.Array:
    """``sample(shape)`` for one batch; inside ``shard_map`` over ``batch_axis``, the draw of
    the *whole* batch, of which this shard keeps its rows, so a data-parallel step draws
    exactly what the one-device step draws."""
    if batch_axis is None:
        return sample(shape)
    b = shape[0]
    full = sample((b * jax.lax.axis_size(batch_axis), *shape[1:]))
    return jax.lax.dynamic_slice_in_dim(full, jax.lax.axis_index(batch_axis) * b, b, 0)


def random_crop(key: jax.Array, x: jax.Array, length: int, batch_axis: str | None = None) -> jax.Array:
    """A window of ``length`` time steps from each row of ``x`` (batch, L, f), starting at an
    offset drawn uniformly from 0..L − length per row: (batch, length, f). The offsets are
    drawn for the whole batch (:func:`batch_draw`), so a data-parallel step crops as the
    one-device step does."""
    spare = x.shape[1] - length
    if spare == 0:
        return x
    offsets = batch_draw(lambda shape: jax.random.randint(key, shape, 0, spare + 1), (x.shape[0],), batch_axis)
    return jax.vmap(lambda row, o: jax.lax.dynamic_slice_in_dim(row, o, length, 0))(x, offsets)


class Dropout(nn.Module):
    """``nn.Dropout`` (same mask, same rng path) that also works under data parallelism.

    With ``batch_axis`` set, the module runs inside ``shard_map`` on one shard of the
    batch and keeps its rows of the whole batch's mask (:func:`batch_draw`), so a
    data-parallel step drops exactly what the one-device step drops."""

    rate: float
    deterministic: bool = False
    batch_axis: str | None = None  # the mesh axis the batch is split over, if any

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        if self.deterministic or self.rate == 0.0:
            return x
        keep = 1.0 - self.rate
        rng = self.make_rng("dropout")
        mask = batch_draw(lambda shape: jax.random.bernoulli(rng, p=keep, shape=shape), x.shape, self.batch_axis)
        return jax.lax.select(mask, x / keep, jnp.zeros_like(x))


# An LSTM cell whose backward pass recomputes its gates from the carried (c, h) and the
# input instead of reading them back from the forward pass (jax.checkpoint, nothing saved).
_RECOMPUTED_LSTM_CELL = nn.remat(nn.OptimizedLSTMCell, policy=jax.checkpoint_policies.nothing_saveable)


class LSTMClassifier(nn.Module):
    """Stacked LSTMs, then a dense head with dropout. Input (batch, time, features).

    The head reads the top LSTM's last hidden state (``readout="last"``, the paper's), or
    the mean of its hidden states over the window (``readout="mean"``: every step's features
    weigh alike, as every step's likelihood does in the physics-residual gate), or, with
    ``per_step``, every hidden state (the parameters are the same in all three).

    ``remat`` recomputes each step's gates in the backward pass instead of storing them, with
    one store of (c, h) a step in place of the gates' dozen: fewer fresh buffers a step. The
    same gradients: bit for bit at XLA's default level on CPU for most batch sizes (tested);
    at batches of 24 and 32 windows a device, the first layer's bias gradients are summed in
    another order (<= 2e-9 apart). On CPU with glibc's malloc, which maps large buffers afresh
    at every step, that trains the Light LSTM faster (its default); with tcmalloc, or for the
    LSTM (its matrix products dominate), recomputing costs more than it saves (README, "Gate
    training throughput")."""

    num_classes: int
    hidden: Sequence[int] = (128, 256)
    dense: Sequence[int] = (512, 128)
    dropout: float = 0.5
    unroll: int = 1  # time steps per iteration of the recurrent scan
    remat: bool = False  # recompute the cells' gates in the backward pass (see above)
    per_step: bool = False  # head on every step: logits (batch, time, K), for streaming training
    readout: str = "last"  # "last" or "mean" hidden state of the top LSTM (see READOUTS)
    batch_axis: str | None = None  # set by data-parallel training (see :class:`Dropout`)

    @nn.compact
    def __call__(self, x: jax.Array, *, train: bool = False) -> jax.Array:
        h = x.astype(jnp.float32)
        cell = _RECOMPUTED_LSTM_CELL if self.remat else nn.OptimizedLSTMCell
        for i, size in enumerate(self.hidden):  # (the cells' names are those flax gives a plain cell)
            rnn = nn.RNN(cell(size, param_dtype=jnp.float32, name=f"OptimizedLSTMCell_{i}"), unroll=self.unroll,
                         name=f"lstm_{i}")
            h = rnn(h)
        if not self.per_step:  # one label per window, from the top LSTM's hidden states
            h = h.mean(axis=1) if self.readout == "mean" else h[:, -1]
        for i, size in enumerate(self.dense):
            h = nn.relu(nn.Dense(size, name=f"dense_{i}")(h))
            h = Dropout(self.dropout, deterministic=not train, batch_axis=self.batch_axis)(h)
        return nn.Dense(self.num_classes, name="logits")(h)


class LSTMStep(nn.Module):
    """One time step of :class:`LSTMClassifier`, with the same parameters.

    ``(carries, x (B, f)) -> (carries, logits (B, K))``; ``carries`` holds one (c, h)
    pair of (B, size) arrays per LSTM layer, zeros at the start of a stream (as
    ``nn.RNN`` starts every window). Dropout is off (inference only).
    """

    num_classes: int
    hidden: Sequence[int] = (128, 256)
    dense: Sequence[int] = (512, 128)
    dropout: float = 0.5

    @nn.compact
    def __call__(self, carries, x: jax.Array):
        h = x.astype(jnp.float32)
        new = []
        for i, size in enumerate(self.hidden):
            c, h = nn.OptimizedLSTMCell(size, param_dtype=jnp.float32, name=f"OptimizedLSTMCell_{i}")(carries[i], h)
            new.append(c)
        for i, size in enumerate(self.dense):
            h = nn.relu(nn.Dense(size, name=f"dense_{i}")(h))
        return tuple(new), nn.Dense(self.num_classes, name="logits")(h)


class MLPClassifier(nn.Module):
    """Per-sample MLP. Input (batch, features)."""

    num_classes: int
    dense: Sequence[int] = (256, 512, 128)
    dropout: float = 0.5
    batch_axis: str | None = None  # set by data-parallel training (see :class:`Dropout`)

    @nn.compact
    def __call__(self, x: jax.Array, *, train: bool = False) -> jax.Array:
        h = x.astype(jnp.float32)
        for i, size in enumerate(self.dense):
            h = nn.relu(nn.Dense(size, name=f"dense_{i}")(h))
            h = Dropout(self.dropout, deterministic=not train, batch_axis=self.batch_axis)(h)
        return nn.Dense(self.num_classes, name="logits")(h)


ARCHITECTURES = {
    "lstm": dict(cls=LSTMClassifier, hidden=(128, 256), dense=(512, 128)),
    "light_lstm": dict(cls=LSTMClassifier, hidden=(16, 32), dense=(256,), remat=True),
    "mlp": dict(cls=MLPClassifier, dense=(256, 512, 128)),
}
TEMPORAL = {"lstm", "light_lstm"}
READOUTS = ("last", "mean")  # what the recurrent gates' head reads (LSTMClassifier.readout)


def build_model(name: str, num_classes: int, **overrides) -> nn.Module:
    """A fresh model by name (see ``ARCHITECTURES``); overrides change layer sizes, dropout or
    the recurrent gates' ``readout`` or ``remat`` (checked here, so a gate loaded from disk is
    checked too)."""
    if overrides.get("readout", READOUTS[0]) not in READOUTS:
        raise GateError(f"readout = {overrides['readout']!r}; valid: {list(READOUTS)} (the top LSTM's last hidden "
                        f"state, or the mean of its hidden states over the window)")
    spec = dict(ARCHITECTURES[name])
    cls = spec.pop("cls")
    options = [f.name for f in dataclasses.fields(cls) if f.name not in ("num_classes", "parent", "name")]
    unknown = sorted(set(overrides) - set(options))
    if unknown:
        raise GateError(f"the {name} gate has no option {unknown[0]!r}; its options: {options}")
    spec.update(overrides)
    if not isinstance(spec.get("remat", False), bool):
        raise GateError(f"remat = {spec['remat']!r} must be true or false (recompute the LSTM cells' gates in the "
                        f"backward pass, or store them)")
    for key in ("hidden", "dense"):
        sizes = spec.get(key, ())
        if not all(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 1 for n in sizes):
            raise GateError(f"{key} = {list(sizes)!r}: layer sizes must be integers >= 1")
    if name in TEMPORAL and not spec["hidden"]:
        raise GateError(f"hidden = []: a {name} gate needs at least one LSTM layer")
    if not 0 <= spec.get("dropout", 0.0) < 1:
        raise GateError(f"dropout = {spec['dropout']!r} must be in [0, 1)")
    return cls(num_classes=num_classes, **spec)


def init_input(model: nn.Module, num_features: int) -> np.ndarray:
    """The smallest input that initialises ``model``: one window of one step for the
    recurrent models (their parameters do not depend on the window length, so one compiled
    init serves every series length), one sample for the MLP."""
    shape = (1, 1, num_features) if isinstance(model, LSTMClassifier) else (1, num_features)
    return np.zeros(shape, np.float32)


def count_params(params) -> int:
    return int(sum(x.size for x in jax.tree.leaves(params)))
