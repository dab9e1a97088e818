"""The optax training loop of the neural gates, with orbax checkpoints.

* Adam with ``learning_rate`` and ``batch_size``.
* Reduce-on-plateau of the **validation** loss: ``optax.contrib.reduce_on_plateau``
  is stepped once per epoch with the validation loss; its scale multiplies the
  learning rate (×0.9 after 10 epochs without improvement by default).
* Early stopping after ``patience`` epochs whose validation loss (or, with
  ``monitor="val_acc"``, accuracy) did not improve by more than ``min_delta`` (1e-4); the
  best weights are kept. The plateau rule always follows the loss.
* Per-epoch history (train/val loss and accuracy, learning rate, epoch seconds).
* An orbax checkpoint every epoch in ``workdir`` (the state and the history, committed
  together); a new call with the same ``workdir`` resumes from the last one. Shuffling
  and dropout keys derive from (seed, epoch), so a resumed run reproduces an
  uninterrupted one exactly on CPU.
* Data-parallel over several devices, also over the devices of several processes
  (:mod:`auvjax.distributed`).
* Optional noise augmentation: fresh Gaussian noise on every training batch, drawn
  inside the step from the same (seed, epoch, step) keys.
* Optional random crops (``crop_length``): training windows longer than the model's
  window, from each of which every step takes a window of ``crop_length`` samples at a
  random offset (:func:`auvjax.gate.models.random_crop`), drawn from the same keys.
* Optional gradient clipping (``clip_norm``): ``optax.clip_by_global_norm`` ahead of Adam,
  on the gradient averaged over all devices.
* Optional decoupled weight decay (``weight_decay``): ``optax.adamw`` instead of Adam, on the
  weight matrices only (kernels; biases are left alone), as in Loshchilov & Hutter (2019).
* Soft targets: ``y_train`` may hold one target distribution (K,) per window instead of a
  label, e.g. a teacher's probabilities mixed with the one-hot label (knowledge
  distillation, ``distill_weight``, :func:`auvjax.gate.distill.distillation_targets`); the loss is
  then the cross-entropy to those targets and the training accuracy counts agreement with their
  argmax. Validation always scores the labels.
* Optional weight averaging (``ema_decay``): an exponential moving average of the
  parameters after every step (:func:`params_ema`), which validation, early stopping and
  the returned gate then use instead of the raw iterate.
"""

from __future__ import annotations

import functools
import json
import logging
import shutil
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from tqdm.auto import tqdm

from auvjax.distributed import global_put, is_primary, local_replica, multiprocess
from auvjax.errors import ConfigError, GateError
from auvjax.files import write_text_atomic
from auvjax.gate.models import batch_draw, init_input, random_crop
from auvjax.provenance import machine_differences, machine_info


log = logging.getLogger("auvjax")

MONITORS = ("val_loss", "val_acc")
# keys added after results were committed and gates cached: at their defaults they reproduce
# what those runs did, so hashes and records leave them out there (TrainConfig.later_settings)
LATER_KEYS = ("ema_decay", "monitor", "clip_norm", "weight_decay", "distill_weight")
# the items of a checkpoint step: the training state and the history of its epochs
CHECKPOINT_ITEMS = ("default", "history")
# what a resumed run must share with the checkpoint's (History.settings): the rest (max_epochs,
# patience, devices, eval_batch_size, progress) may change, e.g. to train on past the old cap
RESUME_KEYS = ("batch_size", "learning_rate", "lr_patience", "lr_factor", "min_delta", "seed", "ema_decay",
               "clip_norm", "weight_decay", "distill_weight")
# the model's fields that do not change its parameter tree (orbax cannot tell them apart), recorded
# with those since session 35; of a history written before, what every run did then, where known
MODEL_RESUME_KEYS = ("dropout", "readout")
# the model's fields a resumed run may change, with a warning: ``remat`` computes the same gradients
# as stored gates, bit for bit at most batch sizes but not all (README, "Recomputed gates"); recorded
# since session 47, the latest run's value (every run stored its gates before session 46)
MODEL_WARNED_KEYS = ("remat",)
BEFORE_RECORDED = {"readout": "last", "distill_weight": 0.0, "remat": False}


@dataclass
class TrainConfig:
    """Training settings (the ``train`` config group)."""

    max_epochs: int = 200
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 20  # early stopping, epochs
    min_delta: float = 1e-4  # smallest improvement of the monitored quantity that counts
    lr_patience: int = 10  # reduce-on-plateau, epochs
    lr_factor: float = 0.9
    seed: int = 0
    resume: bool = True  # continue from a checkpoint in workdir if there is one
    progress: bool = True
    eval_batch_size: int = 1024
    devices: int | None = None  # data parallelism over this many devices (None: all local devices)
    ema_decay: float | None = None  # validate and keep an EMA of the weights (None: the raw weights)
    monitor: str = "val_loss"  # what early stopping and the kept weights follow: val_loss | val_acc
    clip_norm: float | None = None  # clip each step's gradient to this global L2 norm (None: no clipping)
    weight_decay: float = 0.0  # AdamW's decoupled decay of the kernels, per unit learning rate (0: plain Adam)
    distill_weight: float = 0.0  # weight of a teacher's probabilities in the training targets (0: the labels)

    def validate(self) -> TrainConfig:
        for key in ("max_epochs", "batch_size", "patience", "lr_patience", "eval_batch_size"):
            if getattr(self, key) < 1:
                raise ConfigError(f"train.{key} must be >= 1, got {getattr(self, key)}")
        if not self.learning_rate > 0:
            raise ConfigError(f"train.learning_rate must be positive, got {self.learning_rate}")
        if not 0 <= self.min_delta < float("inf"):
            raise ConfigError(f"train.min_delta must be >= 0 and finite, got {self.min_delta}")
        if self.seed < 0:
            raise ConfigError(f"train.seed must be >= 0, got {self.seed}")
        # (several processes: data_mesh says that the job trains on all their devices)
        if self.devices is not None and not multiprocess() and not 1 <= self.devices <= jax.local_device_count():
            raise ConfigError(f"train.devices must be in 1..{jax.local_device_count()} (the local devices), "
                              f"got {self.devices}")
        if not 0 < self.lr_factor <= 1:
            raise ConfigError(f"train.lr_factor must be in (0, 1], got {self.lr_factor}")
        if self.ema_decay is not None and not 0 < self.ema_decay < 1:
            raise ConfigError(f"train.ema_decay must be in (0, 1) or null, got {self.ema_decay}")
        if self.clip_norm is not None and not 0 < self.clip_norm < float("inf"):
            raise ConfigError(f"train.clip_norm must be positive and finite, or null, got {self.clip_norm}")
        if not 0 <= self.weight_decay < float("inf"):
            raise ConfigError(f"train.weight_decay must be >= 0 and finite, got {self.weight_decay}")
        if not 0 <= self.distill_weight <= 1:
            raise ConfigError(f"train.distill_weight must be in [0, 1], got {self.distill_weight}")
        if self.monitor not in MONITORS:
            raise ConfigError(f"train.monitor must be one of {', '.join(MONITORS)}, got {self.monitor!r}")
        return self

    def later_settings(self) -> dict[str, Any]:
        """The ``LATER_KEYS`` this config sets away from their defaults."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name in LATER_KEYS and getattr(self, f.name) != f.default}

    def monitored(self, val_loss: float, val_acc: float) -> float:
        """The quantity early stopping minimises: the validation loss, or the validation
        error rate 1 − accuracy."""
        return val_loss if self.monitor == "val_loss" else 1.0 - val_acc

    def improves(self, score: float, best: float) -> bool:
        """Whether a monitored ``score`` counts as better than ``best`` (by more than ``min_delta``)."""
        return score < best - self.min_delta



@dataclass
class History:
    epoch: list[int] = field(default_factory=list)
    train_loss: list[float] = field(default_factory=list)
    train_acc: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    val_acc: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)
    epoch_s: list[float] = field(default_factory=list)
    best_epoch: int = 0
    stopped: str = ""
    resumed_from: int = 0  # epochs this run restored from a checkpoint (0: a fresh run)
    monitor: str = "val_loss"  # what best_epoch is best in (histories before the key: the loss)
    # the settings the epochs trained with (RESUME_KEYS, the noise augmentation, the crop length and
    # MODEL_RESUME_KEYS, these since session 35, and MODEL_WARNED_KEYS, since session 47); empty in
    # histories written before session 34
    settings: dict[str, Any] = field(default_factory=dict)
    # where its runs trained (auvjax.provenance.machine_info), one record per kind of machine in
    # the order they resumed it; since session 45 (older histories: empty, then this run's)
    machines: list[dict[str, Any]] = field(default_factory=list)

    @property
    def restored_s(self) -> float:
        """Training seconds of the restored epochs (spent by earlier, interrupted runs)."""
        return float(sum(self.epoch_s[: self.resumed_from]))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class ParamsEmaState(NamedTuple):
    ema: Any  # the averaged parameters, a pytree like the parameters


def params_ema(decay: float) -> optax.GradientTransformation:
    """Polyak averaging as the last link of an optax chain: its state keeps
    ``ema ← decay · ema + (1 − decay) · (params + updates)``, the average of the weights
    after each step (started at the initial weights), and the updates pass unchanged. The
    average lives in the optimiser state, so it is checkpointed and sharded with it."""

    def init(params):
        return ParamsEmaState(ema=params)

    def update(updates, state, params=None):
        if params is None:
            raise ValueError("params_ema needs the parameters: call update(updates, state, params)")
        new = optax.apply_updates(params, updates)
        return updates, ParamsEmaState(ema=optax.incremental_update(new, state.ema, 1.0 - decay))

    return optax.GradientTransformation(init, update)


def _kernels(params):
    """The weight decay's mask: the weight matrices (two or more axes), not the biases."""
    return jax.tree.map(lambda p: p.ndim >= 2, params)


class CheckpointMismatchError(GateError):
    """A checkpoint in the training's ``workdir`` was written by another training setup;
    ``reason`` says how, without the advice the message adds."""

    def __init__(self, where: Path, reason: str, fix: str = "delete it"):
        self.reason = f"the checkpoint in {where} {reason}"
        super().__init__(f"{self.reason}; {fix}, use another output directory or set train.resume=false")


def _check_resumed_settings(saved: dict[str, Any], current: dict[str, Any], where: Path) -> list[str]:
    """Refuse to resume a checkpoint whose epochs trained with other settings (``saved``, the
    history's; empty for histories that predate the record, which are not checked). Returns the
    changes that are allowed (:data:`MODEL_WARNED_KEYS`), as ``"key = old there, new here"``."""
    def was(k):  # a key the history predates: its value then where known, else unchecked
        return saved.get(k, BEFORE_RECORDED.get(k, current[k]))

    changed = {k: f"{k} = {was(k)!r} there, {current[k]!r} here" for k in current if saved and was(k) != current[k]}
    refused = [diff for k, diff in changed.items() if k not in MODEL_WARNED_KEYS]
    if refused:
        raise CheckpointMismatchError(where, f"trained with other settings ({', '.join(refused)})",
                                      fix="resume with its settings, delete it")
    return list(changed.values())


def _checkpoint_manager(workdir: Path) -> ocp.CheckpointManager:
    """The orbax manager of ``workdir``/checkpoints: the last two epochs, each step holding the
    training state and the history of its epochs (``CHECKPOINT_ITEMS``)."""
    return ocp.CheckpointManager(workdir / "checkpoints", item_names=CHECKPOINT_ITEMS,
                                 options=ocp.CheckpointManagerOptions(max_to_keep=2, create=True))


def make_optimizer(cfg: TrainConfig) -> optax.GradientTransformation:
    """Adam (AdamW with ``weight_decay``) whose learning rate the plateau rule sets each
    epoch (after the optional gradient clipping, inside the same injected link, so the
    state's first element stays the one holding the learning rate), then the optional
    weight average. Without ``clip_norm``, ``weight_decay`` and ``ema_decay`` the state is
    Adam's alone, so checkpoints of runs made before any of them existed still restore.

    Equal settings give the same object, so the jitted steps memoised on it
    (:func:`make_train_step`) are shared by every training run with those settings."""
    return _optimizer(cfg.learning_rate, cfg.clip_norm, cfg.weight_decay, cfg.ema_decay)


@functools.lru_cache(maxsize=32)
def _optimizer(learning_rate: float, clip_norm: float | None, weight_decay: float,
               ema_decay: float | None) -> optax.GradientTransformation:
    if clip_norm is None and not weight_decay:  # not folded into the wrapper below: it would
        # drop b1, b2, eps... from the injected hyperparameters, and with them the state tree that
        # earlier checkpoints hold
        adam = optax.inject_hyperparams(optax.adam)(learning_rate=learning_rate)
    else:
        def adjusted_adam(learning_rate):
            inner = (optax.adamw(learning_rate, weight_decay=weight_decay, mask=_kernels)
                     if weight_decay else optax.adam(learning_rate))
            return inner if clip_norm is None else optax.chain(optax.clip_by_global_norm(clip_norm), inner)

        adam = optax.inject_hyperparams(adjusted_adam)(learning_rate=learning_rate)
    return adam if ema_decay is None else optax.chain(adam, params_ema(ema_decay))


@functools.lru_cache(maxsize=32)
def _jitted_opt_init(tx: optax.GradientTransformation):
    return jax.jit(tx.init)


@functools.lru_cache(maxsize=8)
def _plateau(factor: float, patience: int, min_delta: float):
    """The reduce-on-plateau transform and its jitted update (eager, each of its ops would
    compile on its own)."""
    plateau = optax.contrib.reduce_on_plateau(factor=factor, patience=patience, rtol=0.0, atol=min_delta,
                                              accumulation_size=1)
    return plateau, jax.jit(plateau.update)


def _cross_entropy(logits, y):
    """Mean cross-entropy to labels y (B,) or to target distributions y (B, K)."""
    if jnp.issubdtype(y.dtype, jnp.floating):
        return optax.softmax_cross_entropy(logits, y).mean()
    return optax.softmax_cross_entropy_with_integer_labels(logits, y).mean()


def _labels(y):
    """Labels of labels (B,) or of target distributions (B, K): their argmax."""
    return y if jnp.issubdtype(y.dtype, jnp.integer) else y.argmax(-1)


@functools.lru_cache(maxsize=64)
def _jitted_apply(model: nn.Module):
    """One jitted inference function per model (flax modules hash by their fields), so
    the training loop's validation and every later ``Gate.predict`` share compilations."""
    return jax.jit(lambda p, x: model.apply({"params": p}, x, train=False))


@functools.lru_cache(maxsize=64)
def _jitted_init(model: nn.Module):
    # jitted: eager init dispatches (and compiles) every initializer's ops one by one
    return jax.jit(model.init)


def pad_rows(xb: np.ndarray, total: int, batch: int) -> np.ndarray:
    """Chunk ``xb`` (n ≤ batch rows) of an input of ``total`` rows, padded with copies of its
    last row to a shape a jitted function has likely compiled already: ``batch`` when the
    input spans several chunks, else the next power of two. So inputs of every size share
    at most log2(batch) + 2 compilations instead of one each. Rows are computed independently,
    but XLA picks kernels by shape: on the LSTM and MLP gates a padded input of 33-60 rows gives
    logits that differ from the unpadded call's in their last float32 bits (up to 6e-7); every
    other size checked, 2-1,024 rows, gives the same bits (session 20)."""
    n = len(xb)
    size = batch if total > batch else min(batch, 1 << max(n - 1, 0).bit_length())
    return xb if size == n else np.concatenate([xb, np.repeat(xb[-1:], size - n, 0)])


def make_predict(model: nn.Module, batch_size: int = 1024):
    """A function (params, X) -> logits, evaluated in jitted batches of a few fixed sizes
    (:func:`pad_rows`)."""
    apply = _jitted_apply(model)

    def predict(params, X: np.ndarray) -> np.ndarray:
        out = []
        for s in range(0, len(X), batch_size):
            xb = X[s:s + batch_size]
            out.append(np.asarray(apply(params, jnp.asarray(pad_rows(xb, len(X), batch_size), jnp.float32)))[:len(xb)])
        return np.concatenate(out) if out else np.empty((0, model.num_classes))

    return predict


def log_softmax_np(logits: np.ndarray) -> np.ndarray:
    """Log-probabilities from logits (..., K), in NumPy float64: an eager JAX op would compile
    once for every new number of windows."""
    z = np.asarray(logits, np.float64)
    z = z - z.max(-1, keepdims=True)
    return z - np.log(np.exp(z).sum(-1, keepdims=True))


def _metrics(predict, params, X, y) -> tuple[float, float]:
    """Mean cross-entropy and accuracy of (X, y), the loss in NumPy float64."""
    logits = predict(params, X)
    logp = log_softmax_np(logits)
    loss = float(-np.take_along_axis(logp, np.asarray(y)[..., None], -1).mean())  # y: (n,) or (n, T)
    return loss, float((logits.argmax(-1) == y).mean())


def replay_early_stopping(hist: History, cfg: TrainConfig) -> tuple[int, int | None]:
    """``(best_epoch, stop_epoch)`` that ``cfg``'s early-stopping rule picks on the recorded
    validation curves of ``hist``; ``stop_epoch`` is None when the rule would train past the
    recorded epochs. The plateau rule follows the loss whatever ``cfg.monitor`` is, so for
    a history of the same training setup this is what a run with ``cfg`` would have done."""
    best, best_epoch, since = np.inf, 0, 0
    for epoch, (loss, acc) in enumerate(zip(hist.val_loss, hist.val_acc), start=1):
        score = cfg.monitored(loss, acc)
        if cfg.improves(score, best):
            best, best_epoch, since = score, epoch, 0
        else:
            since += 1
        if since >= cfg.patience:
            return best_epoch, epoch
    return best_epoch, None


# Data-parallel steps dispatched ahead of the devices at most. Unbounded, XLA:CPU host
# devices deadlock in the gradient all-reduce once thousands of steps are queued (a D100
# epoch, 1,868 steps: "Termination timeout for all reduce" after 40 s, jax 0.10.2).
MAX_IN_FLIGHT = 2


def data_mesh(devices: int | None):
    """A 1-D ``data`` mesh over the first ``devices`` local devices (None: all); None for one.

    In a job of several processes (:mod:`auvjax.distributed`) the mesh spans the devices of
    all of them, and ``devices`` must be left at None."""
    from jax.sharding import Mesh

    if multiprocess():
        if devices is not None and devices != jax.device_count():
            raise ConfigError(f"train.devices = {devices}: a job of {jax.process_count()} processes trains on "
                              f"all {jax.device_count()} of their devices; leave train.devices null")
        return Mesh(np.asarray(jax.devices()), ("data",))
    devs = jax.local_devices()[: devices or None]
    return Mesh(np.asarray(devs), ("data",)) if len(devs) > 1 else None


def data_shardings(mesh):
    """(replicated, batch-split) shardings of a ``data`` mesh: parameters and optimiser
    state are replicated, batches split along their first axis."""
    from jax.sharding import NamedSharding, PartitionSpec

    return NamedSharding(mesh, PartitionSpec()), NamedSharding(mesh, PartitionSpec("data"))


def _std_key(std) -> tuple[float, ...] | None:
    """``augment_std`` (one std per feature) as a memoisation key; the step takes it as it is."""
    return None if std is None else tuple(np.asarray(std, np.float32).ravel().tolist())


def make_train_step(model: nn.Module, tx: optax.GradientTransformation, mesh=None, augment_std=None,
                    crop_length: int | None = None):
    """The jitted step ``(params, opt_state, xb, yb, key, i) -> (params, opt_state, loss, acc)``.

    Its dropout key is ``fold_in(key, i)``, derived inside the step (eager, the fold
    would cost a dispatch per step). ``crop_length`` trains on a random window of that
    many time steps of each row of ``xb`` (offsets from ``fold_in(fold_in(key, i), 2)``);
    ``augment_std`` (per feature, in the units of ``xb``) then adds fresh Gaussian noise
    to every batch, drawn from ``fold_in(fold_in(key, i), 1)``.

    With a ``data`` mesh the step is data-parallel through ``shard_map``: every device
    takes its slice of the batch, the gradients are averaged once (one all-reduce after
    the backward pass) and each device applies the same update to its replica. (Left to
    GSPMD, the partitioner all-reduced the weight gradients inside the backward
    recurrence, once per time step, and two CPU devices trained slower than one.) The
    model's dropout draws the whole batch's mask (``batch_axis``), so the step equals the
    one-device step up to the order of float reductions.

    Steps are memoised on their arguments (flax modules hash by their fields; ``tx`` by
    identity, see :func:`make_optimizer`): a repeat training run of the same architecture
    and settings (an ensemble's members, a sweep's jobs in one process, another seed)
    reuses the traced and compiled step instead of building it again (~3 s for a Light
    LSTM on this CPU)."""
    return _train_step(model, tx, mesh, _std_key(augment_std), crop_length, multiprocess())


@functools.lru_cache(maxsize=32)
def _train_step(model, tx, mesh, std_key, crop_length, across_processes):
    if mesh is None:
        return jax.jit(_step_fn(model, tx, None, std_key, crop_length, across_processes))
    from jax.sharding import PartitionSpec as P

    return jax.jit(jax.shard_map(_step_fn(model.clone(batch_axis="data"), tx, "data", std_key,
                                          crop_length, across_processes),
                                 mesh=mesh,
                                 in_specs=(P(), P(), P("data"), P("data"), P(), P()),
                                 out_specs=(P(), P(), P(), P()), check_vma=False))


def make_gather_step(model: nn.Module, tx: optax.GradientTransformation, augment_std=None,
                     crop_length: int | None = None):
    """The one-device step on device-resident data: ``(params, opt_state, X, y, order, key,
    i)`` trains on the batch ``X[order[i]]`` (``order``: (steps, batch) indices), so a
    step transfers nothing from the host. Memoised as :func:`make_train_step` is."""
    return _gather_step(model, tx, _std_key(augment_std), crop_length, multiprocess())


@functools.lru_cache(maxsize=32)
def _gather_step(model, tx, std_key, crop_length, across_processes):
    step = _step_fn(model, tx, None, std_key, crop_length, across_processes)

    def gather_step(params, opt_state, X, y, order, key, i):
        idx = order[i]
        return step(params, opt_state, X[idx], y[idx], key, i)

    return jax.jit(gather_step)


def _step_fn(model: nn.Module, tx: optax.GradientTransformation, axis: str | None, augment_std,
             crop_length: int | None, across_processes: bool):
    scale = None if augment_std is None else jnp.asarray(augment_std, jnp.float32)

    def step(params, opt_state, xb, yb, key, i):
        step_key = jax.random.fold_in(key, i)
        if crop_length is not None:
            xb = random_crop(jax.random.fold_in(step_key, 2), xb, crop_length, axis)
        if scale is not None:
            noise_key = jax.random.fold_in(step_key, 1)
            xb = xb + scale * batch_draw(lambda shape: jax.random.normal(noise_key, shape, xb.dtype), xb.shape, axis)

        def loss_fn(p):
            logits = model.apply({"params": p}, xb, train=True, rngs={"dropout": step_key})
            return _cross_entropy(logits, yb), logits

        (loss, logits), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        acc = (logits.argmax(-1) == _labels(yb)).mean()
        if axis is not None and across_processes:
            # one all-reduce of one flat vector, not one per leaf: across processes each costs a
            # round trip (gloo on a CPU: 0.8 ms, against 0.16 ms between the devices of one
            # process, where the per-leaf form stays: it keeps earlier runs bit-reproducible)
            flat, unflatten = jax.flatten_util.ravel_pytree((grads, loss, acc))
            grads, loss, acc = unflatten(jax.lax.pmean(flat, axis))
        elif axis is not None:  # equal shards: the mean of the shard means is the batch mean
            grads, loss, acc = jax.lax.pmean((grads, loss, acc), axis)
        updates, opt_state = tx.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss, acc

    return step


def _resume(mgr, last: int, state: dict[str, Any], hist: History, workdir: Path,
            cfg: TrainConfig) -> tuple[dict[str, Any], History]:
    """The training state and history of checkpoint step ``last``; a :class:`CheckpointMismatchError`
    when they are another training setup's (another state tree, monitor or :data:`RESUME_KEYS` setting).
    ``state`` and ``hist`` are this run's fresh ones (``hist`` is kept where the step has no history)."""
    settings = hist.settings
    items = {"default": ocp.args.StandardRestore(state)}
    if (workdir / "checkpoints" / str(last) / "history").exists():  # absent before the item existed
        items["history"] = ocp.args.JsonRestore()
    try:
        restored = mgr.restore(last, args=ocp.args.Composite(**items))
    except ValueError as err:  # orbax: the saved tree is not this run's state
        raise CheckpointMismatchError(workdir / "checkpoints", "was written by another training setup (model, "
                                      "class count, train.ema_decay, train.clip_norm or train.weight_decay "
                                      "set or not)") from err
    state = restored["default"]
    hist_path = workdir / "history.json"
    saved = (restored["history"] if "history" in items
             else json.loads(hist_path.read_text()) if hist_path.exists() else None)
    if saved is not None:
        hist = History(**saved)
        if hist.monitor != cfg.monitor:  # best_val and since_best measure another quantity
            raise CheckpointMismatchError(workdir / "checkpoints", f"early-stops on {hist.monitor}, "
                                          f"this run on train.monitor={cfg.monitor}")
        warned = _check_resumed_settings(hist.settings, settings, workdir / "checkpoints")
        if warned:  # allowed: the same gradients, but not bit for bit at every batch size
            log.warning("resuming %s with %s: the epochs from here on may differ in the last bits from an "
                        "uninterrupted run", workdir / "checkpoints", "; ".join(warned))
            hist.settings.update({k: settings[k] for k in MODEL_WARNED_KEYS if k in settings})
        moved = machine_differences(hist.machines[-1]) if hist.machines else []
        if moved:  # allowed, but the epochs from here on follow another path
            log.warning("resuming %s, trained on another kind of machine (%s): the epochs from here on will not be "
                        "bit-identical to an uninterrupted run there", workdir / "checkpoints", "; ".join(moved))
        if moved or not hist.machines:  # (a history from before the record: this run's alone)
            hist.machines.append(machine_info())
        n = int(state["epoch"])
        for k in ("epoch", "train_loss", "train_acc", "val_loss", "val_acc", "lr", "epoch_s"):
            setattr(hist, k, getattr(hist, k)[:n])  # history matches the checkpoint
        hist.stopped = ""  # this run says why it stops (a resume may raise max_epochs)
        hist.resumed_from = n
    return state, hist


def train_network(model: nn.Module, X_train: np.ndarray, y_train: np.ndarray, X_val: np.ndarray,
                  y_val: np.ndarray, cfg: TrainConfig, workdir: str | Path | None = None,
                  desc: str = "training", init_params: Any = None,
                  augment_std: np.ndarray | None = None,
                  crop_length: int | None = None, restart_mismatched: bool = False) -> tuple[Any, History]:
    """Train ``model`` on standardised inputs; returns the best parameters and the history.

    ``y_train`` holds integer labels (n,), or float target distributions (n, K) (soft targets,
    see the module docstring); ``y_val`` holds labels.

    ``init_params`` starts from given weights (fine-tuning) instead of a fresh init.
    ``augment_std`` (one per feature, standardised units) adds fresh Gaussian noise to
    every training batch; ``crop_length`` trains on a random window of that many time
    steps of each (longer) training window, redrawn every step. The validation windows
    are used as given. A checkpoint in ``workdir`` of another training setup stops the call
    with a ``GateError``, or, with ``restart_mismatched``, is deleted (with a warning) and the
    training starts from scratch.

    With several devices the training is data-parallel (see :func:`make_train_step`):
    each batch is split over the ``data`` mesh axis and the parameters and optimiser
    state are replicated, so the result equals the one-device run up to the order of
    float reductions."""
    cfg.validate()
    X_train = np.asarray(X_train, np.float32)
    n = len(X_train)
    bs = min(cfg.batch_size, n)
    mesh = data_mesh(cfg.devices)  # a bad device setting stops the call before any compilation
    if mesh is not None and bs % mesh.devices.size:
        raise ConfigError(f"train.batch_size = {bs} must be divisible by the {mesh.devices.size} devices of "
                          f"data-parallel training (or set train.devices)")
    if crop_length is not None and not (X_train.ndim == 3 and 1 <= crop_length <= X_train.shape[1]):
        raise GateError(f"crop_length = {crop_length} needs training windows (n, L, f) with L >= crop_length, "
                        f"got shape {X_train.shape}")
    X_val = np.asarray(X_val, np.float32)
    key = jax.random.key(cfg.seed)
    init_key, key = jax.random.split(key)
    params = _jitted_init(model)(init_key, jnp.asarray(init_input(model, X_train.shape[-1])))["params"]
    if init_params is not None:
        if jax.tree.structure(init_params) != jax.tree.structure(params) or any(
                a.shape != b.shape for a, b in zip(jax.tree.leaves(init_params), jax.tree.leaves(params))):
            raise GateError("init_params do not match the model's parameters (another architecture or class count)")
        params = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), init_params)
    tx = make_optimizer(cfg)
    plateau, plateau_update = _plateau(cfg.lr_factor, cfg.lr_patience, cfg.min_delta)
    state = {"params": params, "opt_state": _jitted_opt_init(tx)(params), "plateau": plateau.init(params),
             "best_params": params, "epoch": jnp.asarray(0), "best_val": jnp.asarray(np.inf),
             "since_best": jnp.asarray(0)}
    settings = {**{k: getattr(cfg, k) for k in RESUME_KEYS},
                "augment_std": None if augment_std is None else np.asarray(augment_std, float).tolist(),
                "crop_length": crop_length,
                **{k: getattr(model, k) for k in MODEL_RESUME_KEYS + MODEL_WARNED_KEYS if hasattr(model, k)}}
    hist = History(monitor=cfg.monitor, settings=settings, machines=[machine_info()])

    mgr = None

    def write_history() -> None:  # the readable copy; process 0 writes it for all
        if is_primary():
            write_text_atomic(workdir / "history.json", json.dumps(hist.as_dict(), indent=1))

    if workdir is not None:
        workdir = Path(workdir).absolute()
        workdir.mkdir(parents=True, exist_ok=True)
        # each step holds the state and the history of its epochs ("history"), committed together,
        # so a kill at any moment resumes with both; history.json is the readable copy
        mgr = _checkpoint_manager(workdir)
        last = mgr.latest_step()
        if last is not None and cfg.resume:
            try:
                state, hist = _resume(mgr, last, state, hist, workdir, cfg)
            except CheckpointMismatchError as err:
                if not restart_mismatched or multiprocess():  # (several processes share the folder)
                    raise
                log.warning("%s: training from scratch", err.reason)
                mgr.close()
                shutil.rmtree(workdir / "checkpoints")
                mgr = _checkpoint_manager(workdir)

    predict = make_predict(model, cfg.eval_batch_size)
    if mesh is not None:
        replicated, batched = data_shardings(mesh)
        state = global_put(state, replicated)
        train_step = make_train_step(model, tx, mesh, augment_std, crop_length)
    else:  # the training set lives on the device; each step gathers its batch there
        X_dev, y_dev = jnp.asarray(X_train), jnp.asarray(y_train)
        train_step = make_gather_step(model, tx, augment_std, crop_length)
    steps = max(1, n // bs)  # full batches only: one compiled shape
    start = int(state["epoch"])
    bar = tqdm(range(start, cfg.max_epochs), desc=desc, disable=not (cfg.progress and is_primary()), leave=False,
               initial=start, total=cfg.max_epochs)
    params, opt_state = state["params"], state["opt_state"]
    for epoch in bar:
        if int(state["since_best"]) >= cfg.patience:
            hist.stopped = f"early stopping: no {cfg.monitor} improvement for {cfg.patience} epochs"
            break
        t0 = time.perf_counter()
        order = np.random.default_rng([cfg.seed, epoch]).permutation(n)[:steps * bs].reshape(steps, bs)
        ekey = jax.random.fold_in(key, epoch)
        losses, accs = [], []
        if mesh is None:
            order_dev = jnp.asarray(order)
        for s in range(steps):
            if mesh is None:
                params, opt_state, loss, acc = train_step(params, opt_state, X_dev, y_dev, order_dev, ekey, s)
            else:
                idx = order[s]
                params, opt_state, loss, acc = train_step(params, opt_state, global_put(X_train[idx], batched),
                                                          global_put(y_train[idx], batched), ekey, s)
            losses.append(loss), accs.append(acc)
            if mesh is not None and s >= MAX_IN_FLIGHT:
                losses[s - MAX_IN_FLIGHT].block_until_ready()
        train_loss, train_acc = (float(np.mean(v)) for v in jax.device_get((losses, accs)))
        # the weights to validate and keep: the average when the optimiser keeps one
        kept = params if cfg.ema_decay is None else opt_state[-1].ema
        val_loss, val_acc = _metrics(predict, local_replica(kept), X_val, y_val)
        # reduce-on-plateau of the validation loss: one optax plateau step per epoch
        # its state does not depend on the updates: none are passed, so the compiled step
        # does not scale (and copy) every parameter each epoch
        _, pstate = plateau_update(updates={}, state=state["plateau"], value=val_loss)
        hyper = (opt_state if cfg.ema_decay is None else opt_state[0]).hyperparams  # Adam's state
        lr = float(hyper["learning_rate"])
        hyper["learning_rate"] = jnp.asarray(cfg.learning_rate * pstate.scale)
        score = cfg.monitored(val_loss, val_acc)
        improved = cfg.improves(score, float(state["best_val"]))
        state = {"params": params, "opt_state": opt_state, "plateau": pstate,
                 "best_params": kept if improved else state["best_params"],
                 "epoch": jnp.asarray(epoch + 1),
                 "best_val": jnp.asarray(score) if improved else state["best_val"],
                 "since_best": jnp.asarray(0 if improved else int(state["since_best"]) + 1)}
        if multiprocess():  # the new leaves (scores, learning rate) as global arrays, as jit and orbax need
            state = global_put(state, replicated)
            params, opt_state = state["params"], state["opt_state"]
        if improved:
            hist.best_epoch = epoch + 1
        for k, v in (("epoch", epoch + 1), ("train_loss", train_loss), ("train_acc", train_acc),
                     ("val_loss", val_loss), ("val_acc", val_acc), ("lr", lr),
                     ("epoch_s", time.perf_counter() - t0)):
            getattr(hist, k).append(v)
        bar.set_postfix(loss=f"{train_loss:.3f}", val_acc=f"{val_acc:.3f}", lr=f"{lr:.2e}")
        if mgr is not None:
            # a host copy in one process: orbax then writes numpy arrays instead of moving each
            # device array's slices to the host itself (a Light LSTM epoch's save on two CPU
            # devices: 0.93 -> 0.37 s); the restore puts them back on the devices of `state`
            saved = state if multiprocess() else jax.device_get(state)
            mgr.save(epoch + 1, args=ocp.args.Composite(default=ocp.args.StandardSave(saved),
                                                         history=ocp.args.JsonSave(hist.as_dict())))
            mgr.wait_until_finished()
            write_history()
    else:
        if not hist.stopped:
            hist.stopped = f"max_epochs ({cfg.max_epochs})"
    bar.close()
    if mgr is not None:
        write_history()
        mgr.close()
    return local_replica(state["best_params"]), hist
